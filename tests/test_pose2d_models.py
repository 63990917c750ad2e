"""Tests of the 2D pose CNNs (rposelib.pose2d.models, mpm, rpm, hourglass)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from hypothesis import given, settings
from hypothesis import strategies as st

from rposelib.errors import ConfigError, ShapeError, ValueRangeError
from rposelib.pose2d.models import (
    ARCHITECTURES,
    PAD_VALUE,
    PoseCNN,
    build_model,
    count_parameters,
    denormalize_depth,
    heatmap_to_image_coords,
    image_to_heatmap_coords,
    model_config,
    normalize_depth,
    output_grid_shape,
    predict_maps,
)
from rposelib.skeleton import NUM_JOINTS, NUM_LIMBS

ARCHS = ("mpm", "rpm", "hg")
PAPER_PARAMS = {"mpm": 304.9e3, "rpm": 2.84e6, "hg": 12.9e6}
EXPECTED = {"mpm": (8, 4), "rpm": (8, 2), "hg": (4, 2)}  # stride, stages


@pytest.fixture(scope="module")
def models() -> dict[str, PoseCNN]:
    return {a: build_model(a, seed=0).eval() for a in ARCHS}


# ----------------------------------------------------------------------------- shapes


@pytest.mark.parametrize("arch", ARCHS)
@pytest.mark.parametrize("hw", [(1, 1), (33, 47), (64, 64), (61, 90), (24, 17)])
def test_output_shapes_per_stage(models, arch, hw):
    model = models[arch]
    h_in, w_in = hw
    with torch.no_grad():
        outs = model(torch.zeros(2, 1, h_in, w_in))
    stride, stages = EXPECTED[arch]
    assert model.stride == stride and model.arch == arch and model.num_stages == stages
    assert isinstance(outs, list) and len(outs) == stages
    h, w = math.ceil(h_in / stride), math.ceil(w_in / stride)
    assert model.output_shape(h_in, w_in) == (h, w) == output_grid_shape(h_in, w_in, stride)
    for hm, paf in outs:
        assert hm.shape == (2, NUM_JOINTS + 1, h, w)
        assert paf.shape == (2, 2 * NUM_LIMBS, h, w)
        assert hm.dtype == paf.dtype == torch.float32
        assert torch.isfinite(hm).all() and torch.isfinite(paf).all()


@pytest.mark.parametrize("arch", ARCHS)
def test_internal_padding_is_right_bottom_with_no_reading(models, arch):
    # An odd-sized input gives exactly the crop of the explicitly padded input's output,
    # so output cell (i, j) means the same input pixels whatever the frame size.
    model = models[arch]
    g = torch.Generator().manual_seed(1)
    x = torch.rand(1, 1, 29, 45, generator=g) - 0.5
    m = model.input_multiple
    padded = F.pad(x, (0, (-45) % m, 0, (-29) % m), value=PAD_VALUE)
    with torch.no_grad():
        outs = model(x)
        outs_p = model(padded)
    h, w = model.output_shape(29, 45)
    for (hm, paf), (hm_p, paf_p) in zip(outs, outs_p, strict=True):
        torch.testing.assert_close(hm, hm_p[..., :h, :w])
        torch.testing.assert_close(paf, paf_p[..., :h, :w])


def test_channel_counts_follow_skeleton_size():
    model = build_model("mpm", num_joints=5, num_limbs=4, num_stages=2, width=16, seed=0)
    outs = model(torch.zeros(1, 1, 16, 24))
    assert len(outs) == 2
    assert outs[-1][0].shape == (1, 6, 2, 3) and outs[-1][1].shape == (1, 8, 2, 3)


@pytest.mark.parametrize(
    "bad",
    [
        torch.zeros(1, 2, 16, 16),
        torch.zeros(1, 16, 16),
        torch.zeros(1, 1, 16, 16, dtype=torch.int64),
    ],
)
def test_forward_rejects_bad_input(models, bad):
    with pytest.raises(ShapeError, match=r"\(B, 1, H, W\)|floating"):
        models["mpm"](bad)


# ----------------------------------------------------------------------------- parameters


@pytest.mark.parametrize("arch", ARCHS)
def test_parameter_count_within_15_percent_of_paper(models, arch):
    n = count_parameters(models[arch])
    assert abs(n - PAPER_PARAMS[arch]) / PAPER_PARAMS[arch] < 0.15, n
    # BatchNorm running statistics are buffers, not parameters
    assert n == sum(p.numel() for p in models[arch].parameters())


def test_count_parameters_trainable_only():
    model = build_model("mpm", num_stages=1, width=8, seed=0)
    total = count_parameters(model)
    for p in model.features.parameters():
        p.requires_grad_(False)
    frozen = sum(p.numel() for p in model.features.parameters())
    assert count_parameters(model) == total - frozen
    assert count_parameters(model, trainable_only=False) == total


# ----------------------------------------------------------------------------- normalize_depth


def test_normalize_depth_mapping_numpy():
    d = np.array([[0.0, 2.0, 4.0], [8.0, 10.0, -1.0]], dtype=np.float64)
    x = normalize_depth(d)
    assert x.dtype == np.float32 and x.shape == d.shape
    np.testing.assert_allclose(x, [[-0.5, -0.25, 0.0], [0.5, 0.5, -0.5]], atol=1e-7)


def test_normalize_depth_mapping_tensor_keeps_dtype_and_shape():
    d = torch.tensor([[[0.0, 1.0, 8.0, 9.5]]], dtype=torch.float64)
    x = normalize_depth(d)
    assert isinstance(x, torch.Tensor) and x.dtype == torch.float64 and x.shape == d.shape
    torch.testing.assert_close(x, torch.tensor([[[-0.5, -0.375, 0.5, 0.5]]], dtype=torch.float64))
    xi = normalize_depth(torch.tensor([0, 4, 12]))
    assert xi.dtype == torch.float32
    torch.testing.assert_close(xi, torch.tensor([-0.5, 0.0, 0.5]))


@pytest.mark.parametrize("bad", [np.array([1.0, np.nan]), torch.tensor([np.inf, 2.0])])
def test_normalize_depth_rejects_non_finite(bad):
    with pytest.raises(ValueRangeError, match="non-finite"):
        normalize_depth(bad)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(0.0, 8.0, width=32), min_size=1, max_size=20))
def test_normalize_depth_is_linear_on_range_and_inverts(values):
    d = np.array(values, dtype=np.float32)
    x = normalize_depth(d)
    assert np.all(x >= -0.5) and np.all(x <= 0.5)
    np.testing.assert_allclose(x, d / 8.0 - 0.5, atol=1e-6)
    np.testing.assert_allclose(denormalize_depth(x), d, atol=1e-5)
    t = normalize_depth(torch.from_numpy(d))
    np.testing.assert_allclose(t.numpy(), x, atol=1e-7)


# ----------------------------------------------------------------------------- coordinates


def test_heatmap_to_image_coords_pixel_centres():
    uv = np.array([[0.0, 0.0], [1.0, 2.0], [0.5, 0.25]])
    np.testing.assert_allclose(
        heatmap_to_image_coords(uv, 8), [[3.5, 3.5], [11.5, 19.5], [7.5, 5.5]]
    )
    np.testing.assert_allclose(heatmap_to_image_coords(uv, 4)[1], [5.5, 9.5])
    np.testing.assert_allclose(heatmap_to_image_coords(uv, 1), uv)
    # the score column of (..., 3) keypoints passes through
    kp = torch.tensor([[[2.0, 3.0, 0.7]]])
    out = heatmap_to_image_coords(kp, 4)
    torch.testing.assert_close(out, torch.tensor([[[9.5, 13.5, 0.7]]]))
    assert kp[0, 0, 0] == 2.0  # input not modified


@settings(max_examples=50, deadline=None)
@given(
    st.lists(st.tuples(st.floats(-5, 700), st.floats(-5, 500)), min_size=1, max_size=10),
    st.sampled_from([1, 2, 4, 8]),
)
def test_coordinate_mappings_invert(points, stride):
    uv = np.array(points, dtype=np.float64)
    back = heatmap_to_image_coords(image_to_heatmap_coords(uv, stride), stride)
    np.testing.assert_allclose(back, uv, atol=1e-9)


def test_coordinate_mapping_matches_output_cells(models):
    # The last output cell of every grid maps inside the input frame (possibly in the
    # padded margin's first block), and cell (i, j) maps to its block centre.
    for arch, model in models.items():
        s = model.stride
        h, w = model.output_shape(240, 320)
        last = heatmap_to_image_coords(np.array([w - 1.0, h - 1.0]), s)
        assert 0 <= last[0] <= 320 - 1 + s and 0 <= last[1] <= 240 - 1 + s, arch
        assert last[0] == (w - 1) * s + (s - 1) / 2


@pytest.mark.parametrize("bad", [np.zeros((4,)), np.zeros((3, 4)), np.float32(1.0)])
def test_coordinate_mapping_rejects_bad_shapes(bad):
    with pytest.raises(ShapeError, match=r"\(\.\.\., 2\)"):
        heatmap_to_image_coords(bad, 8)


def test_coordinate_mapping_rejects_bad_stride():
    with pytest.raises(ValueRangeError):
        heatmap_to_image_coords(np.zeros((1, 2)), 0)
    with pytest.raises(ValueRangeError):
        output_grid_shape(0, 10, 8)


# ----------------------------------------------------------------------------- build / config


@pytest.mark.parametrize("arch", ARCHS)
def test_determinism_with_seed(arch):
    kw = {"hg": {"hg_channels": 32, "inter_channels": 16, "stem_channels": 8, "depth": 2}}.get(
        arch, {"width": 16}
    )
    rng_before = torch.get_rng_state()
    a = build_model(arch, seed=7, **kw).eval()
    b = build_model(arch, seed=7, **kw).eval()
    c = build_model(arch, seed=8, **kw).eval()
    assert torch.equal(torch.get_rng_state(), rng_before)  # global RNG untouched
    sa, sb, sc = a.state_dict(), b.state_dict(), c.state_dict()
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    assert any(not torch.equal(sa[k], sc[k]) for k in sa if sa[k].is_floating_point())
    x = torch.rand(1, 1, 40, 56, generator=torch.Generator().manual_seed(0)) - 0.5
    with torch.no_grad():
        for (ha, pa), (hb, pb) in zip(a(x), b(x), strict=True):
            assert torch.equal(ha, hb) and torch.equal(pa, pb)


def test_build_model_errors():
    with pytest.raises(ConfigError, match="unknown architecture 'vgg'"):
        build_model("vgg")
    with pytest.raises(ConfigError, match="unknown architecture"):
        build_model(None)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=r"unknown option\(s\) \['num_stacks'\]"):
        build_model("mpm", num_stacks=2)
    with pytest.raises(ConfigError, match="num_stages"):
        build_model("rpm", num_stages=0)
    with pytest.raises(ConfigError, match="width"):
        build_model("mpm", width="64")
    with pytest.raises(ConfigError, match="num_joints"):
        build_model("hg", num_joints=0)
    with pytest.raises(ConfigError, match="PoseCNN"):
        model_config(torch.nn.Linear(2, 2))
    assert build_model("MPM", num_stages=1, width=8).arch == "mpm"
    assert set(ARCHITECTURES) == set(ARCHS)


@pytest.mark.parametrize("arch", ARCHS)
def test_model_config_rebuilds_model(models, arch):
    cfg = model_config(models[arch])
    assert cfg["arch"] == arch and cfg["num_joints"] == NUM_JOINTS
    assert json.loads(json.dumps(cfg)) == cfg  # plain python, checkpoint-safe
    rebuilt = build_model(**cfg)
    rebuilt.load_state_dict(models[arch].state_dict(), strict=True)
    assert model_config(rebuilt) == cfg
    assert count_parameters(rebuilt) == count_parameters(models[arch])


def test_model_config_non_default():
    m = build_model("hg", num_stacks=3, depth=2, hg_channels=32, inter_channels=16, seed=0)
    cfg = model_config(m)
    assert cfg["num_stacks"] == 3 and cfg["depth"] == 2 and m.input_multiple == 16
    assert len(m(torch.zeros(1, 1, 20, 20))) == 3


# ----------------------------------------------------------------------------- gradients


@pytest.mark.parametrize("arch", ARCHS)
def test_gradients_reach_every_parameter(models, arch):
    # The training loss sums every stage's loss (intermediate supervision); every
    # parameter must receive a gradient (no dead layers, no bias cancelled by a BN).
    model = build_model(**model_config(models[arch]), seed=0).train()
    x = torch.rand(2, 1, 48, 64, generator=torch.Generator().manual_seed(0)) - 0.5
    loss = sum(hm.square().mean() + paf.square().mean() for hm, paf in model(x))
    loss.backward()
    for name, p in model.named_parameters():
        assert p.grad is not None, name
        assert torch.isfinite(p.grad).all(), name
        assert p.grad.abs().sum() > 0, name


@pytest.mark.parametrize("arch", ARCHS)
def test_every_stage_supervises_the_shared_trunk(arch):
    # Intermediate supervision: a loss on any single stage reaches the first layer.
    kw = {"hg": {"hg_channels": 32, "inter_channels": 16, "stem_channels": 8, "depth": 2}}.get(
        arch, {"width": 16}
    )
    model = build_model(arch, seed=0, **kw).train()
    first = next(model.parameters())
    x = torch.rand(2, 1, 32, 32, generator=torch.Generator().manual_seed(0)) - 0.5
    for t in range(model.num_stages):
        model.zero_grad(set_to_none=True)
        hm, paf = model(x)[t]
        (hm.mean() + paf.square().mean()).backward()
        assert first.grad is not None and first.grad.abs().sum() > 0, t


# ----------------------------------------------------------------------------- predict_maps


def test_predict_maps_matches_forward_and_restores_mode():
    model = build_model("mpm", num_stages=2, width=16, seed=0).train()
    rng = np.random.default_rng(0)
    depth = rng.uniform(0.0, 9.0, size=(3, 30, 41)).astype(np.float32)
    depth[:, :5] = 0.0
    hm, paf = predict_maps(model, depth, batch_size=2)
    assert model.training  # mode restored
    assert hm.shape == (3, NUM_JOINTS + 1, 4, 6) and paf.shape == (3, 2 * NUM_LIMBS, 4, 6)
    assert hm.dtype == np.float32
    model.eval()
    with torch.no_grad():
        ref_hm, ref_paf = model(normalize_depth(torch.from_numpy(depth))[:, None])[-1]
    np.testing.assert_allclose(hm, ref_hm.numpy(), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(paf, ref_paf.numpy(), rtol=1e-5, atol=1e-6)
    hm1, paf1 = predict_maps(model, depth[1], stage=0)
    assert hm1.shape == (NUM_JOINTS + 1, 4, 6) and paf1.shape == (2 * NUM_LIMBS, 4, 6)
    with pytest.raises(ShapeError, match=r"\(H, W\)"):
        predict_maps(model, depth[:, None])
    with pytest.raises(ValueRangeError, match="stage 2"):
        predict_maps(model, depth, stage=2)
