"""Regressor models, standardisation, inference speed-ups and checkpoints."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from rposelib.errors import CheckpointError, ConfigError, ShapeError
from rposelib.pose3d.regressor import (
    VARIANTS,
    PoseRegressor,
    RegressorConfig,
    build_regressor,
    count_parameters,
    dequantize_rows,
    fast_regressor,
    fit_standardizer,
    fuse_batchnorm,
    load_regressor,
    parameter_summary,
    quantize_rows,
    save_regressor,
)
from rposelib.skeleton import NUM_JOINTS

J = NUM_JOINTS


def _poses(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    target = (rng.normal(size=(n, J, 3)) * 0.3 + [0.0, 0.0, 3.0]).astype(np.float32)
    lifted = (target + rng.normal(size=target.shape) * 0.03 + [0, 0, -0.05]).astype(np.float32)
    return lifted, target


def _zero_last(model: PoseRegressor) -> None:
    with torch.no_grad():
        model.out.weight.zero_()
        model.out.bias.zero_()


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_shapes(variant: str) -> None:
    m = build_regressor(variant, width=32, num_blocks=2, seed=0)
    assert m.config.zero_init and float(m.out.weight.detach().abs().sum()) == 0.0
    C = VARIANTS[variant]["channels"]
    z = torch.randn(5, J, C)
    assert m(z).shape == (5, J, 3)
    lifted, _ = _poses(7)
    out = m.predict(lifted, conf=np.ones((7, J), np.float32))
    assert out.shape == (7, J, 3) and out.dtype == np.float32


def test_paper_size_parameter_count() -> None:
    # one FC + BN per block, width 2048, 3 blocks: the paper's "about 12.7 M"
    m = build_regressor("rpose", width=2048, num_blocks=3)
    assert count_parameters(m) == 12_787_757
    assert count_parameters(build_regressor("rpose_conf", width=2048)) == 12_787_757 + 15 * 2048
    assert "12,787,757" in parameter_summary(m)


@pytest.mark.parametrize("variant", ["rpose", "rpose_noprior"])
def test_zero_residual_returns_input(variant: str) -> None:
    lifted, target = _poses(50)
    stats = fit_standardizer(lifted, target, shared=True)
    m = build_regressor(variant, width=16, num_blocks=1, stats=stats, seed=1)
    _zero_last(m)
    np.testing.assert_allclose(m.predict(lifted), lifted, atol=1e-5)


def test_confidence_pooling_shortcut_drops_fourth_column() -> None:
    lifted, target = _poses(20)
    stats = fit_standardizer(lifted, target, shared=True)
    m = build_regressor("rpose_conf", width=16, num_blocks=1, stats=stats, seed=2)
    _zero_last(m)
    conf = np.random.default_rng(3).uniform(0, 1, (20, J)).astype(np.float32)
    out = m.predict(lifted, conf)
    assert out.shape == (20, J, 3)
    np.testing.assert_allclose(out, lifted, atol=1e-5)
    # the confidence does enter the network when the last layer is not zero
    m2 = build_regressor("rpose_conf", width=16, num_blocks=1, stats=stats, seed=2, zero_init=False)
    assert not np.allclose(m2.predict(lifted, conf), m2.predict(lifted, conf * 0.1))
    with pytest.raises(ShapeError, match="confidence"):
        m.predict(lifted)


def test_creg_has_no_shortcut() -> None:
    lifted, target = _poses(20)
    stats = fit_standardizer(lifted, target, shared=False)
    m = build_regressor("creg", width=16, num_blocks=1, stats=stats, seed=0)
    _zero_last(m)
    # f = 0 -> output is the target mean, whatever the input
    out = m.predict(lifted)
    np.testing.assert_allclose(out, np.broadcast_to(stats.out_mean, out.shape), atol=1e-5)


def test_residual_model_refuses_separate_stats() -> None:
    lifted, target = _poses(20)
    with pytest.raises(ConfigError, match="shared"):
        build_regressor("rpose", width=8, stats=fit_standardizer(lifted, target, shared=False))


@settings(max_examples=20, deadline=None)
@given(st.integers(2, 40), st.integers(0, 10_000), st.booleans())
def test_standardisation_round_trip(n: int, seed: int, shared: bool) -> None:
    lifted, target = _poses(n, seed)
    s = fit_standardizer(lifted, target, shared=shared)
    z = s.standardize_target(target)
    np.testing.assert_allclose(s.destandardize_target(z), target, atol=1e-5)
    np.testing.assert_allclose(z.mean(0), 0.0, atol=2e-3)
    assert np.all(s.in_std > 0) and np.all(s.out_std > 0)
    if shared:
        np.testing.assert_array_equal(s.in_mean, s.out_mean)


def test_standardizer_ignores_invalid_joints() -> None:
    lifted, target = _poses(30)
    valid = np.ones((30, J), bool)
    valid[:10, 0] = False
    t2 = target.copy()
    t2[:10, 0] = 1e3
    a = fit_standardizer(lifted, t2, valid)
    b = fit_standardizer(lifted[10:], target[10:])
    np.testing.assert_allclose(a.out_mean[0], b.out_mean[0], atol=1e-5)


def test_bad_config_and_input() -> None:
    with pytest.raises(ConfigError, match="variant"):
        RegressorConfig(variant="nope")
    m = build_regressor("rpose", width=8, num_blocks=1)
    with pytest.raises(ShapeError, match=r"\(N, 15, 3\)"):
        m.predict(np.zeros((3, 14, 3), np.float32))
    bad = np.zeros((2, J, 3), np.float32)
    bad[0, 0, 0] = np.nan
    with pytest.raises(ShapeError, match="NaN"):
        m.predict(bad)


@pytest.mark.parametrize("variant", ["rpose", "rpose_conf"])
def test_fused_and_quantised_match(variant: str) -> None:
    lifted, target = _poses(64)
    stats = fit_standardizer(lifted, target)
    m = build_regressor(variant, width=64, num_blocks=2, stats=stats, seed=0, zero_init=False)
    m.train()
    for _ in range(3):  # give the BN running statistics non-trivial values
        m(m.standardize(torch.from_numpy(lifted), torch.ones(64, J)))
    m.eval()
    conf = np.ones((64, J), np.float32)
    ref = m.predict(lifted, conf)
    fused = fuse_batchnorm(m)
    np.testing.assert_allclose(fused.predict(lifted, conf), ref, atol=1e-5)
    q = fast_regressor(m, int8=True)
    assert np.abs(q.predict(lifted, conf) - ref).max() < 0.05


def test_checkpoint_round_trip(tmp_path) -> None:
    lifted, target = _poses(30)
    m = build_regressor(
        "rpose_conf", width=16, num_blocks=2, stats=fit_standardizer(lifted, target), seed=4
    )
    path = save_regressor(tmp_path / "r.pt", m, trained_on={"data": "random"})
    # plain weights_only loading works on the file
    raw = torch.load(path, weights_only=True)
    assert raw["kind"] == "regressor" and raw["model"] == "rpose_conf"
    m2, ck = load_regressor(path, return_checkpoint=True)
    assert ck["trained_on"] == {"data": "random"}
    conf = np.full((30, J), 0.5, np.float32)
    np.testing.assert_array_equal(m.eval().predict(lifted, conf), m2.predict(lifted, conf))
    np.testing.assert_array_equal(m2.stats().out_std, m.stats().out_std)
    with pytest.raises(CheckpointError, match="rpose"):
        load_regressor(path, variant="creg")


def test_checkpoint_rejects_wrong_format(tmp_path) -> None:
    bad = tmp_path / "bad.pt"
    torch.save({"format": "something-else", "state_dict": {}}, bad)
    with pytest.raises(CheckpointError, match="format"):
        load_regressor(bad)
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="junk.pt"):
        load_regressor(junk)
    with pytest.raises(CheckpointError, match="does not exist"):
        load_regressor(tmp_path / "missing.pt")


def test_checkpoint_rejects_mismatched_weights(tmp_path) -> None:
    from rposelib.checkpoints import load_checkpoint, save_checkpoint

    m = build_regressor("rpose", width=16, num_blocks=1)
    p = save_regressor(tmp_path / "r.pt", m)
    ck = load_checkpoint(p)
    cfg = dict(ck["config"], width=32)
    save_checkpoint(
        tmp_path / "w.pt", "rpose", cfg, ck["state_dict"], stats=ck["stats"], kind="regressor"
    )
    with pytest.raises(CheckpointError, match="width 32"):
        load_regressor(tmp_path / "w.pt")


@pytest.mark.parametrize("variant", ["rpose", "rpose_conf", "creg"])
def test_fast_regressor_matches_eval_model(variant: str) -> None:
    from rposelib.pose3d.regressor import fast_regressor

    lifted, target = _poses(64)
    stats = fit_standardizer(lifted, target, shared=variant != "creg")
    m = build_regressor(variant, width=64, num_blocks=2, stats=stats, seed=0, zero_init=False)
    m.train()
    for _ in range(3):
        m(m.standardize(torch.from_numpy(lifted), torch.ones(64, J)))
    m.eval()
    conf = np.random.default_rng(0).uniform(0, 1, (64, J)).astype(np.float32)
    ref = m.predict(lifted, conf)
    np.testing.assert_allclose(fast_regressor(m).predict(lifted, conf), ref, atol=1e-4)
    q = fast_regressor(m, int8=True).predict(lifted, conf)
    assert 0 < np.abs(q - ref).max() < 0.05
    # a zero residual network is still the identity after folding (residual variants)
    if variant != "creg":
        _zero_last(m)
        np.testing.assert_allclose(
            fast_regressor(m, int8=True).predict(lifted, conf), lifted, atol=1e-5
        )


@pytest.mark.parametrize("variant", ["rpose", "rpose_conf", "creg"])
def test_predict_equals_the_torch_formula_in_every_chunk_and_keeps_train_mode(variant) -> None:
    """predict's numpy (de)standardisation gives the torch formula's floats exactly."""
    lifted, target = _poses(11, seed=4)
    stats = fit_standardizer(lifted, target, shared=VARIANTS[variant]["residual"])
    m = build_regressor(variant, width=16, num_blocks=1, stats=stats, seed=3, zero_init=False)
    conf = np.random.default_rng(5).uniform(0, 1, (11, J)).astype(np.float32)
    c = conf if variant == "rpose_conf" else None
    m.eval()
    with torch.inference_mode():
        x = torch.from_numpy(lifted)
        ref = m(m.standardize(x, None if c is None else torch.from_numpy(c)))
        ref = (ref * m.out_std + m.out_mean).numpy()
    m.train()
    for bs in (4096, 4, 1):
        out = m.predict(lifted, c, batch_size=bs)
        assert out.dtype == np.float32 and out.shape == ref.shape and m.training
        if bs >= len(lifted):
            np.testing.assert_array_equal(out, ref)
        else:  # a smaller matmul may sum in another order: float32 rounding only
            np.testing.assert_allclose(out, ref, rtol=0, atol=1e-6)
    np.testing.assert_array_equal(m.predict(torch.from_numpy(lifted), c), ref)


@settings(max_examples=40, deadline=None)
@given(
    rows=st.integers(1, 9),
    cols=st.integers(1, 17),
    scale=st.floats(1e-6, 1e3),
    seed=st.integers(0, 2**31 - 1),
    zero_row=st.booleans(),
    bits=st.integers(2, 8),
)
def test_int8_rows_round_trip_within_half_a_step(rows, cols, scale, seed, zero_row, bits) -> None:
    w = torch.from_numpy(np.random.default_rng(seed).normal(size=(rows, cols)) * scale).float()
    if zero_row:
        w[0] = 0.0
    bias = torch.arange(rows, dtype=torch.float32)
    mean = torch.ones(3, 2)  # 2-D standardisation buffers are kept as they are
    sd = {"fc.weight": w, "fc.bias": bias, "in_mean": mean}
    q = quantize_rows(sd, pack=False, bits=bits)
    top = 2 ** (bits - 1) - 1
    assert q["fc.weight"].dtype == torch.int8 and q["fc.weight"].shape == w.shape
    assert int(q["fc.weight"].abs().max()) <= top
    assert q["fc.bias"] is bias and q["in_mean"] is mean
    back = dequantize_rows(q)
    assert set(back) == {"fc.weight", "fc.bias", "in_mean"}
    step = w.abs().amax(dim=1, keepdim=True) / top
    assert bool((torch.abs(back["fc.weight"] - w) <= 0.5 * step * (1 + 1e-5) + 1e-30).all())
    assert bool((back["fc.weight"][0] == 0).all()) if zero_row else True
    # LZMA-packed: a 1-D byte stream and the shape beside it, the same weights back
    packed = quantize_rows(sd, bits=lambda key: bits)
    assert packed["fc.weight"].dtype == torch.uint8 and packed["fc.weight"].ndim == 1
    assert packed["fc.weight.int8_shape"].tolist() == [rows, cols]
    assert torch.equal(dequantize_rows(packed)["fc.weight"], back["fc.weight"])


def test_int8_checkpoint_loads_close_and_refuses_a_missing_scale(tmp_path) -> None:
    from rposelib.checkpoints import load_checkpoint, save_checkpoint
    from rposelib.pose3d.train import strip_training_state

    lifted, target = _poses(50)
    m = build_regressor(
        "creg",
        width=32,
        num_blocks=2,
        stats=fit_standardizer(lifted, target),
        seed=1,
        zero_init=False,
    )
    m.eval()
    p = save_regressor(tmp_path / "r.pt", m)
    q = strip_training_state(p, tmp_path / "q.pt", int8=True)
    assert q.stat().st_size < p.stat().st_size
    m8 = load_regressor(q)
    err = np.abs(m8.predict(lifted) - m.predict(lifted)).max()
    assert 0 < err < 0.01  # metres: int8 rows move the output, by millimetres
    ck = load_checkpoint(q)
    sd = {k: t for k, t in ck["state_dict"].items() if k != "inp.weight.int8_scale"}
    save_checkpoint(
        tmp_path / "bad.pt", "creg", ck["config"], sd, stats=ck["stats"], kind="regressor"
    )
    with pytest.raises(CheckpointError, match=r"bad.pt \[state_dict\]\[inp.weight\].*scale"):
        load_regressor(tmp_path / "bad.pt")


def test_shipped_regressors_keep_7_bits_in_the_hidden_blocks(tmp_path) -> None:
    from rposelib.checkpoints import load_checkpoint
    from rposelib.pose3d.train import ship_bits, strip_training_state

    lifted, target = _poses(30)
    stats = fit_standardizer(lifted, target)
    m = build_regressor("rpose", width=16, num_blocks=2, stats=stats, zero_init=False)
    q = strip_training_state(save_regressor(tmp_path / "r.pt", m), tmp_path / "q.pt", int8=True)
    back = dequantize_rows(load_checkpoint(q)["state_dict"])
    for k, t in m.state_dict().items():
        if k.endswith("weight") and t.ndim == 2:
            top = 2 ** (ship_bits(k) - 1) - 1
            assert top == (63 if k.startswith("blocks.") else 127), k
            steps = back[k] / (t.abs().amax(dim=1, keepdim=True) / top)
            assert float((steps - steps.round()).abs().max()) < 1e-3, k  # on that grid
    with pytest.raises(CheckpointError, match="bits for 'fc.weight' must be 2-8"):
        quantize_rows({"fc.weight": torch.ones(2, 2)}, bits=9)
    for t in (torch.ones(3), torch.ones(0, 4)):
        with pytest.raises(CheckpointError, match="no rows to quantise"):
            quantize_rows({"fc.bias": t}, select=lambda k, t: True)


def test_dequantize_refuses_malformed_int8_tensors() -> None:
    q = quantize_rows({"fc.weight": torch.ones(3, 4)}, pack=False)
    p = quantize_rows({"fc.weight": torch.ones(3, 4)})
    key, shape = "fc.weight.int8_scale", "fc.weight.int8_shape"
    cases = {
        "at least 2-D": {"fc.weight": torch.ones(3, dtype=torch.int8), key: q[key]},
        "positive scale": {**q, key: torch.tensor([1.0, float("nan"), 1.0])},
        "no int8 weight": {"fc.weight": torch.ones(3, 4), key: torch.ones(3)},
        "stream is damaged": {**p, "fc.weight": p["fc.weight"][:-3]},
        "its shape .3, 5. needs 15": {**p, shape: torch.tensor([3, 5])},
        ">= 2 positive sizes": {**p, shape: torch.tensor([12])},
        "int64 shape": {**p, shape: torch.tensor(12)},
    }
    for msg, sd in cases.items():
        with pytest.raises(CheckpointError, match=msg):
            dequantize_rows(sd, "x.pt [state_dict]")


def test_shipping_flags_say_what_the_file_holds(tmp_path) -> None:
    from rposelib.checkpoints import load_checkpoint
    from rposelib.pose3d.train import strip_training_state

    lifted, target = _poses(30)
    m = build_regressor("rpose", width=16, num_blocks=1, stats=fit_standardizer(lifted, target))
    p = save_regressor(tmp_path / "r.pt", m)
    q = strip_training_state(p, tmp_path / "q.pt", int8=True)
    extra = load_checkpoint(strip_training_state(q, tmp_path / "copy.pt"))["extra"]
    assert extra.get("stored_int8") and not extra.get("stored_half")  # a plain copy stays int8
    h = load_checkpoint(strip_training_state(q, tmp_path / "h.pt", half=True))
    assert h["extra"].get("stored_half") and not h["extra"].get("stored_int8")
    sd = h["state_dict"]
    assert sd["inp.weight"].dtype == torch.float16 and sd["in_mean"].dtype == torch.float32
    assert not any(k.endswith(".int8_scale") for k in sd)
