"""The regressor training loop: loss goes down, determinism, resume, validation."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from rposelib.errors import CheckpointError, ConfigError, ShapeError
from rposelib.pose3d.regressor import load_regressor
from rposelib.pose3d.train import (
    COMPACT,
    PAPER,
    PairData,
    TrainConfig,
    regression_loss,
    strip_training_state,
    train_regressor,
    with_overrides,
)
from rposelib.skeleton import NUM_JOINTS

J = NUM_JOINTS


def _data(n: int, seed: int = 0) -> PairData:
    rng = np.random.default_rng(seed)
    root = rng.uniform([-1, -0.5, 2], [1, 0.5, 5], (n, 1, 3))
    target = root + rng.normal(size=(n, J, 3)) * 0.25
    # lifted = surface points: shifted towards the camera along z, plus noise
    lifted = target + [0.0, 0.0, -0.08] + rng.normal(size=target.shape) * 0.01
    conf = rng.uniform(0.5, 1.0, (n, J))
    return PairData(lifted, conf, target, np.ones((n, J), bool))


def _cfg(**kw) -> TrainConfig:
    base = dict(width=64, num_blocks=2, epochs=4, batch_size=32, lr_halve_every=2, seed=0)
    base.update(kw)
    return TrainConfig(**base)


def test_settings() -> None:
    assert PAPER.width == 2048 and PAPER.epochs == 200 and PAPER.lr_halve_every == 20
    assert PAPER.batch_size == 128 and PAPER.lr == 1e-3 and PAPER.num_blocks == 3
    assert COMPACT.setting == "compact" and COMPACT.width < PAPER.width
    assert with_overrides(COMPACT, epochs=3, width=None).epochs == 3
    with pytest.raises(ConfigError):
        TrainConfig(variant="bad")


@pytest.mark.parametrize("variant", ["rpose", "rpose_conf", "creg"])
def test_tiny_run_lowers_loss(variant: str) -> None:
    train, val = _data(256, 0), _data(64, 1)
    _, hist = train_regressor(_cfg(variant=variant), train, val, progress=False)
    assert len(hist) == 4
    assert hist[-1]["train_loss"] < hist[0]["train_loss"]
    assert hist[-1]["val_loss"] < hist[0]["val_loss"]
    assert [h["lr"] for h in hist] == [1e-3, 1e-3, 5e-4, 5e-4]


def test_residual_beats_coordinates_when_people_are_anywhere() -> None:
    train, val = _data(512, 0), _data(128, 1)
    _, hr = train_regressor(_cfg(variant="rpose", epochs=3), train, val, progress=False)
    _, hc = train_regressor(_cfg(variant="creg", epochs=3), train, val, progress=False)
    assert hr[-1]["val_mpjpe_cm"] < hc[-1]["val_mpjpe_cm"]


def test_deterministic_on_cpu() -> None:
    train = _data(128)
    m1, h1 = train_regressor(_cfg(epochs=2), train, progress=False)
    m2, h2 = train_regressor(_cfg(epochs=2), train, progress=False)
    assert [h["train_loss"] for h in h1] == [h["train_loss"] for h in h2]
    for (k, a), b in zip(m1.state_dict().items(), m2.state_dict().values(), strict=True):
        assert torch.equal(a, b), k


def test_resume_continues_exactly(tmp_path) -> None:
    train, val = _data(128), _data(32, 1)
    full, hf = train_regressor(_cfg(epochs=4), train, val, progress=False)
    ck = tmp_path / "r.pt"
    train_regressor(_cfg(epochs=2), train, val, checkpoint=ck, progress=False)
    res, hr = train_regressor(
        _cfg(epochs=4), train, val, checkpoint=ck, resume=True, progress=False
    )
    assert len(hr) == 4
    np.testing.assert_allclose(
        [h["train_loss"] for h in hr], [h["train_loss"] for h in hf], rtol=1e-6
    )
    for a, b in zip(full.state_dict().values(), res.state_dict().values(), strict=True):
        torch.testing.assert_close(a, b)
    with pytest.raises(CheckpointError, match="differs"):
        train_regressor(_cfg(epochs=5, lr=1e-4), train, checkpoint=ck, resume=True, progress=False)


def test_resume_of_a_checkpoint_from_before_loss_beta(tmp_path) -> None:
    """A training config without ``loss_beta`` was trained with beta = 1."""
    from rposelib.checkpoints import load_checkpoint, save_checkpoint

    train = _data(64)
    ck = tmp_path / "old.pt"
    train_regressor(_cfg(epochs=1, loss_beta=1.0), train, checkpoint=ck, progress=False)
    c = load_checkpoint(ck)
    del c["extra"]["train_config"]["loss_beta"]
    save_checkpoint(
        ck, c["model"], c["config"], c["state_dict"], c.get("stats"), c.get("trained_on"),
        c["extra"], kind=c["kind"],
    )  # fmt: skip
    _, hist = train_regressor(
        _cfg(epochs=2, loss_beta=1.0), train, checkpoint=ck, resume=True, progress=False
    )
    assert len(hist) == 2
    with pytest.raises(CheckpointError, match="loss_beta"):
        train_regressor(_cfg(epochs=3), train, checkpoint=ck, resume=True, progress=False)


def test_mirrored_pairs() -> None:
    """Mirroring negates camera x, swaps left and right, and undoes itself."""
    from rposelib.skeleton import JOINT_NAMES

    d = _data(16)
    valid = d.valid.copy()
    valid[:, JOINT_NAMES.index("L_Hand")] = False
    d = PairData(d.lifted, d.conf, d.target, valid)
    m = d.mirrored()
    r, left = JOINT_NAMES.index("R_Hand"), JOINT_NAMES.index("L_Hand")
    np.testing.assert_array_equal(m.lifted[:, r, 0], -d.lifted[:, left, 0])
    np.testing.assert_array_equal(m.target[:, left, 1:], d.target[:, r, 1:])
    np.testing.assert_array_equal(m.conf[:, r], d.conf[:, left])
    assert not m.valid[:, r].any() and m.valid[:, left].all()
    head = JOINT_NAMES.index("Head")
    np.testing.assert_array_equal(m.lifted[:, head], d.lifted[:, head] * [-1, 1, 1])
    back = m.mirrored()
    for k in ("lifted", "conf", "target", "valid"):
        np.testing.assert_array_equal(getattr(back, k), getattr(d, k))
    both = PairData.concatenate([d, m])
    assert len(both) == 32
    np.testing.assert_array_equal(both.lifted[16:], m.lifted)


def test_mirror_augmentation_trains_resumes_and_is_symmetric(tmp_path) -> None:
    train, val = _data(128), _data(32, 1)
    model, hist = train_regressor(_cfg(epochs=2, mirror=True), train, val, progress=False)
    _, plain = train_regressor(_cfg(epochs=2), train, val, progress=False)
    assert hist[-1]["train_loss"] != plain[-1]["train_loss"]
    # the standardisation is fitted on both images: mirror-symmetric statistics
    from rposelib.skeleton import FLIP_PERM

    st = model.stats()
    np.testing.assert_allclose(st.in_mean[:, 0], -st.in_mean[FLIP_PERM, 0], atol=1e-5)
    np.testing.assert_allclose(st.in_std, st.in_std[FLIP_PERM], rtol=1e-5)
    ck = tmp_path / "m.pt"
    train_regressor(_cfg(epochs=1, mirror=True), train, val, checkpoint=ck, progress=False)
    _, hr = train_regressor(
        _cfg(epochs=2, mirror=True), train, val, checkpoint=ck, resume=True, progress=False
    )
    np.testing.assert_allclose(
        [h["train_loss"] for h in hr], [h["train_loss"] for h in hist], rtol=1e-6
    )
    with pytest.raises(CheckpointError, match="mirror"):
        train_regressor(_cfg(epochs=3), train, checkpoint=ck, resume=True, progress=False)


def test_slim_half_checkpoint(tmp_path) -> None:
    train = _data(64)
    ck = tmp_path / "r.pt"
    model, _ = train_regressor(_cfg(epochs=1), train, checkpoint=ck, progress=False)
    slim = strip_training_state(ck, tmp_path / "slim.pt", half=True)
    assert slim.stat().st_size < ck.stat().st_size
    m2, c2 = load_regressor(slim, return_checkpoint=True)
    assert "optimizer" not in c2["extra"] and c2["extra"]["history"]
    np.testing.assert_allclose(m2.predict(train.lifted), model.predict(train.lifted), atol=2e-3)


def test_loss_masks_invalid_joints() -> None:
    p = torch.zeros(2, J, 3)
    t = torch.zeros(2, J, 3)
    t[0, 0] = 100.0
    v = torch.ones(2, J, dtype=torch.bool)
    assert float(regression_loss(p, t, v)) > 0
    v[0, 0] = False
    assert float(regression_loss(p, t, v)) == 0.0


def test_loss_beta_sets_quadratic_to_linear_switch() -> None:
    """Per coordinate: 0.5 d^2 / beta below beta, d - 0.5 beta above; summed over xyz."""
    p = torch.zeros(1, J, 3)
    t = torch.zeros(1, J, 3)
    t[0, :, 0] = 0.5  # one coordinate off by 0.5 standard deviations
    v = torch.ones(1, J, dtype=torch.bool)
    assert float(regression_loss(p, t, v, beta=1.0)) == pytest.approx(0.5 * 0.25)
    assert float(regression_loss(p, t, v, beta=0.05)) == pytest.approx(0.5 - 0.025)
    assert TrainConfig().loss_beta == 0.05


def test_bad_pairs() -> None:
    with pytest.raises(ShapeError):
        PairData(np.zeros((3, J, 3)), np.zeros((3, J)), np.zeros((3, J, 2)), np.ones((3, J), bool))
    bad = np.zeros((3, J, 3))
    bad[0, 0, 0] = np.nan
    with pytest.raises(ShapeError, match="NaN"):
        PairData(bad, np.zeros((3, J)), np.zeros((3, J, 3)), np.ones((3, J), bool))


def test_device_argument_trains_and_returns_a_cpu_model() -> None:
    train = _data(128)
    m1, h1 = train_regressor(_cfg(epochs=1), train, progress=False)
    m2, h2 = train_regressor(_cfg(epochs=1), train, progress=False, device=torch.device("cpu"))
    assert h1[0]["train_loss"] == h2[0]["train_loss"]
    assert all(p.device.type == "cpu" for p in m2.parameters())
    with pytest.raises(RuntimeError):
        train_regressor(_cfg(epochs=1), train, progress=False, device="no_such_device")
