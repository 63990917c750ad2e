"""Training: a tiny run learns, is deterministic, resumes exactly, and the CLI drives it."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from rposelib.camera import ITOP_XTION, PANOPTIC_KINECT2
from rposelib.checkpoints import load_checkpoint, save_checkpoint
from rposelib.cli import main
from rposelib.errors import CheckpointError, ConfigError
from rposelib.experiments.detectors import publish_detector
from rposelib.experiments.synthetic import parse_synth_spec, synth_frames
from rposelib.pose2d.detector import Detector
from rposelib.pose2d.train import (
    TrainConfig,
    load_history,
    load_samples,
    make_batch,
    prepare_samples,
    save_samples,
    stage_loss,
    state_path,
    train,
)
from rposelib.skeleton import NUM_JOINTS, NUM_LIMBS
from rposelib.testing.layouts import simple_frames


@pytest.fixture(scope="module")
def samples():
    frames = simple_frames(3, ITOP_XTION, 1, seed=0) + simple_frames(2, PANOPTIC_KINECT2, 2, seed=1)
    return prepare_samples(frames, 0.5)


def tiny_cfg(**kw):
    base = dict(
        epochs=2, batch_size=2, steps_per_epoch=2, canvas=(64, 64), seed=0, threads=1,
        model={"num_stages": 1},
    )  # fmt: skip
    base.update(kw)
    return TrainConfig(**base)


def test_prepare_and_batch_shapes(samples):
    assert samples[0].depth.shape == (120, 160) and samples[0].depth.dtype == np.float16
    assert samples[3].joints.shape == (2, NUM_JOINTS, 2)
    cfg = tiny_cfg()
    x, heat, pafs = make_batch(samples[:3], np.random.default_rng(0), cfg, stride=8)
    assert x.shape == (3, 1, 64, 64) and x.dtype == torch.float32
    assert heat.shape == (3, NUM_JOINTS + 1, 8, 8) and pafs.shape == (3, 2 * NUM_LIMBS, 8, 8)
    assert float(x.min()) >= -0.5 and float(x.max()) <= 0.5


def test_tiny_run_writes_checkpoint_and_is_deterministic(samples, tmp_path):
    val = {"itop": simple_frames(1, ITOP_XTION, 1, seed=9)}
    m1, h1 = train(tiny_cfg(), samples, val, out=tmp_path / "a.pt", progress=False, log=None)
    m2, _ = train(tiny_cfg(), samples, None, out=None, progress=False, log=None)
    for (k, a), b in zip(m1.state_dict().items(), m2.state_dict().values(), strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=0, msg=k)
    assert len(h1["loss"]) == 2 and np.all(np.isfinite(h1["loss"]))
    assert set(h1["fscore"][-1]) == {"itop"}
    ck = load_checkpoint(tmp_path / "a.pt", kind="pose2d")
    assert ck["model"] == "mpm" and ck["config"]["input_scale"] == 0.5
    assert "optimizer" not in ck["extra"]
    assert "optimizer" in load_checkpoint(state_path(tmp_path / "a.pt"))["extra"]
    assert load_history(tmp_path / "a.pt")["loss"] == h1["loss"]
    det = Detector.from_checkpoint(tmp_path / "a.pt")
    assert det.model.num_stages == 1
    out = det(simple_frames(1, ITOP_XTION, 1, seed=4)[0].depth)
    assert len(out) == 1 and out[0].shape[1:] == (NUM_JOINTS, 3)
    # a different seed gives different weights
    m3, _ = train(tiny_cfg(seed=1), samples, None, progress=False, log=None)
    assert any(
        not torch.equal(a, b)
        for a, b in zip(m1.state_dict().values(), m3.state_dict().values(), strict=True)
    )


def test_resume_continues_exactly(samples, tmp_path):
    full, _ = train(tiny_cfg(), samples, None, out=tmp_path / "full.pt", progress=False, log=None)
    train(tiny_cfg(epochs=1), samples, None, out=tmp_path / "part.pt", progress=False, log=None)
    resumed, hist = train(
        tiny_cfg(), samples, None, out=tmp_path / "part.pt", resume=True, progress=False, log=None
    )
    assert len(hist["loss"]) == 2
    for a, b in zip(full.state_dict().values(), resumed.state_dict().values(), strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=0)


def test_fine_tune_from_init(samples, tmp_path):
    train(tiny_cfg(epochs=1), samples, None, out=tmp_path / "pre.pt", progress=False, log=None)
    model, _ = train(
        tiny_cfg(epochs=1, arch="rpm"), samples, None, init=tmp_path / "pre.pt",
        progress=False, log=None,
    )  # fmt: skip
    assert model.arch == "mpm"  # the init checkpoint's architecture wins


def _assert_same_samples(one, two) -> None:
    assert len(two) == len(one)
    for a, b in zip(one, two, strict=True):
        np.testing.assert_array_equal(a.depth, b.depth)
        np.testing.assert_array_equal(a.joints, b.joints)
        np.testing.assert_array_equal(a.labelled, b.labelled)
        assert a.source == b.source


def test_synth_samples_are_the_same_from_several_processes():
    from rposelib.experiments.detectors import synth_samples

    spec = "itop:3,itop_v2:2"
    one = synth_samples(spec, 1000, 0.5, "self", progress=False)
    two = synth_samples(spec, 1000, 0.5, "self", progress=False, workers=2)
    assert [s.source for s in one] == ["itop"] * 3 + ["itop_v2"] * 2
    _assert_same_samples(one, two)
    with pytest.raises(ConfigError, match="workers"):
        list(synth_frames("itop", 1, 0, progress=False, workers=0))


def test_synth_spec_parsing():
    assert parse_synth_spec("itop:20, panoptic:5") == [("itop", 20), ("panoptic", 5)]
    for bad in ("itop", "itop:x", "itop:0", ""):
        with pytest.raises(ConfigError):
            parse_synth_spec(bad)


def test_cli_train2d(tmp_path, capsys):
    out = tmp_path / "cli.pt"
    rc = main([
        "train2d", "--arch", "mpm", "--synth", "itop:2", "--val-synth", "itop:1",
        "--epochs", "1", "--steps-per-epoch", "1", "--batch-size", "2", "--canvas", "64x64",
        "--threads", "1", "--out", str(out), "--no-progress",
    ])  # fmt: skip
    assert rc == 0 and out.is_file()
    ck = load_checkpoint(out, kind="pose2d")
    assert ck["trained_on"]["synth"] == "itop:2"
    assert main(["train2d", "--out", str(tmp_path / "x.pt")]) == 1  # no data: clear error
    assert "needs --data" in capsys.readouterr().err


def test_sample_cache_round_trip(samples, tmp_path):
    path = save_samples(tmp_path / "s.npz", samples)
    _assert_same_samples(samples, load_samples(path))


def test_weighted_loss():
    heat = torch.zeros(1, NUM_JOINTS + 1, 4, 4)
    heat[0, 0, 1, 1] = 1.0
    pafs = torch.zeros(1, 2 * NUM_LIMBS, 4, 4)
    pred = [(torch.zeros_like(heat), torch.zeros_like(pafs))]
    plain = stage_loss(pred, heat, pafs)
    torch.testing.assert_close(plain, torch.mean(heat**2))
    weighted = stage_loss(pred, heat, pafs, pos_weight=5.0)
    torch.testing.assert_close(weighted, 5.0 * plain)
    # errors on the background are not re-weighted
    off = [(torch.full_like(heat, 0.1), torch.zeros_like(pafs))]
    zero = torch.zeros_like(heat)
    torch.testing.assert_close(
        stage_loss(off, zero, pafs, pos_weight=5.0), stage_loss(off, zero, pafs)
    )


def test_stop_after_then_resume_equals_one_run(samples, tmp_path):
    full, _ = train(tiny_cfg(pos_weight=3.0), samples, None, progress=False, log=None)
    cfg = tiny_cfg(pos_weight=3.0, stop_after=1)
    _, h1 = train(cfg, samples, None, out=tmp_path / "s.pt", progress=False, log=None)
    assert len(h1["loss"]) == 1
    again, h2 = train(
        tiny_cfg(pos_weight=3.0), samples, None, out=tmp_path / "s.pt", resume=True,
        progress=False, log=None,
    )  # fmt: skip
    assert len(h2["loss"]) == 2 and len(h2["step_loss"]) == 4
    for a, b in zip(full.state_dict().values(), again.state_dict().values(), strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=0)


def test_publish_detector(samples, tmp_path):
    train(tiny_cfg(epochs=1), samples, None, out=tmp_path / "t.pt", progress=False, log=None)
    res = publish_detector(tmp_path / "t.pt", tmp_path / "pub.pt", tune_frames=1,
                           notes={"stage": "test"})  # fmt: skip
    assert len(res["tuning"]) == 36 and set(res["val_f"]) == {"itop", "panoptic"}
    ck = load_checkpoint(tmp_path / "pub.pt", kind="pose2d")
    assert ck["trained_on"]["stage"] == "test" and "optimizer" not in ck["extra"]
    det = Detector.from_checkpoint(tmp_path / "pub.pt")
    assert det.params.to_dict() == res["grouping"] and det.flip_test == res["flip_test"]
    # a new input scale, untuned: the weights, grouping, flip test and tuning record stay
    again = publish_detector(tmp_path / "pub.pt", tmp_path / "s.pt", input_scale=0.55)
    ck2 = load_checkpoint(tmp_path / "s.pt", kind="pose2d")
    assert again["input_scale"] == ck2["config"]["input_scale"] == 0.55
    assert ck2["trained_on"]["input_scale_set"] == {"from": det.input_scale, "to": 0.55}
    assert ck2["config"]["grouping"] == ck["config"]["grouping"]
    assert ck2["extra"]["grouping_tuning"] == ck["extra"]["grouping_tuning"]
    for k, t in ck["state_dict"].items():
        assert torch.equal(t, ck2["state_dict"][k])
    assert Detector.from_checkpoint(tmp_path / "s.pt").input_scale == 0.55
    with pytest.raises(ConfigError, match="input_scale"):
        publish_detector(tmp_path / "pub.pt", tmp_path / "x.pt", input_scale=5.0)
    # int8 rows (one scale per output channel, LZMA-packed): a smaller file, close outputs
    publish_detector(tmp_path / "pub.pt", tmp_path / "q.pt", precision="int8")
    ck8 = load_checkpoint(tmp_path / "q.pt", kind="pose2d")
    packed = [k for k, t in ck8["state_dict"].items() if k + ".int8_shape" in ck8["state_dict"]]
    assert packed and all(ck8["state_dict"][k].dtype == torch.uint8 for k in packed)
    assert ck8["extra"]["stored_int8"] and "stored_int8" not in ck["extra"]
    assert (tmp_path / "q.pt").stat().st_size < 0.6 * (tmp_path / "pub.pt").stat().st_size
    det8 = Detector.from_checkpoint(tmp_path / "q.pt")
    x = torch.from_numpy(np.random.default_rng(3).uniform(-0.5, 0.5, (1, 1, 64, 64))).float()
    with torch.no_grad():
        ref, got = det.model(x), det8.model(x)
    for r, g in zip(ref, got, strict=True):
        r, g = (r[-1], g[-1]) if isinstance(r, list | tuple) else (r, g)
        assert 0 < float((r - g).abs().max()) < 0.05 * float(r.abs().max())
    # a plain copy of the int8 file stays int8; a damaged stream is refused, naming the file
    publish_detector(tmp_path / "q.pt", tmp_path / "q2.pt")
    assert load_checkpoint(tmp_path / "q2.pt")["extra"]["stored_int8"]
    assert main(["publish2d", str(tmp_path / "pub.pt"), str(tmp_path / "q3.pt"),
                 "--precision", "int8"]) == 0  # fmt: skip
    assert load_checkpoint(tmp_path / "q3.pt")["extra"]["stored_int8"]
    # float16: half the weights' bytes, outputs within float16 rounding, the flag follows
    publish_detector(tmp_path / "q.pt", tmp_path / "h.pt", precision="float16")
    ckh = load_checkpoint(tmp_path / "h.pt")
    assert ckh["extra"]["stored_half"] and "stored_int8" not in ckh["extra"]
    assert all(not k.endswith((".int8_scale", ".int8_shape")) for k in ckh["state_dict"])
    with torch.no_grad():
        half = Detector.from_checkpoint(tmp_path / "h.pt").model(x)
    for g, h in zip(got, half, strict=True):
        g, h = (g[-1], h[-1]) if isinstance(g, list | tuple) else (g, h)
        assert float((g - h).abs().max()) < 0.01 * float(g.abs().max())
    with pytest.raises(ConfigError, match="precision"):
        publish_detector(tmp_path / "pub.pt", tmp_path / "x.pt", precision="int4")
    sd = dict(ck8["state_dict"])
    sd[packed[0]] = sd[packed[0]][:-4]
    save_checkpoint(tmp_path / "bad.pt", ck8["model"], ck8["config"], sd, kind="pose2d")
    with pytest.raises(CheckpointError, match=r"bad.pt \[state_dict\]\[.*damaged"):
        Detector.from_checkpoint(tmp_path / "bad.pt")


def _max_diff(a: torch.nn.Module | dict, b: torch.nn.Module | dict) -> float:
    sa = a if isinstance(a, dict) else a.state_dict()
    sb = b if isinstance(b, dict) else b.state_dict()
    return max(
        float((x.double() - y.double()).abs().max())
        for x, y in zip(sa.values(), sb.values(), strict=True)
        if x.dtype.is_floating_point
    )


def test_weight_average_is_published_and_raw_weights_kept(samples, tmp_path):
    raw, _ = train(tiny_cfg(), samples, None, progress=False, log=None)
    avg, _ = train(
        tiny_cfg(ema=0.5), samples, None, out=tmp_path / "e.pt", progress=False, log=None
    )
    st = load_checkpoint(state_path(tmp_path / "e.pt"), kind="pose2d-state")
    # the average does not change the training trajectory: the state keeps the raw weights
    assert _max_diff(raw, st["state_dict"]) == 0.0
    # ...and the model file and the returned model hold the average, which lags the raw weights
    pub = load_checkpoint(tmp_path / "e.pt", kind="pose2d")["state_dict"]
    assert _max_diff(avg, pub) == 0.0
    assert _max_diff(avg, st["extra"]["ema"]) == 0.0
    assert _max_diff(avg, raw) > 0.0
    # a tiny decay follows the raw weights
    follow, _ = train(tiny_cfg(ema=1e-9), samples, None, progress=False, log=None)
    assert _max_diff(follow, raw) < 1e-5


def test_weight_average_resumes_exactly(samples, tmp_path):
    full, _ = train(tiny_cfg(ema=0.9), samples, None, progress=False, log=None)
    cfg = tiny_cfg(ema=0.9, stop_after=1)
    train(cfg, samples, None, out=tmp_path / "r.pt", progress=False, log=None)
    again, _ = train(
        tiny_cfg(ema=0.9), samples, None, out=tmp_path / "r.pt", resume=True,
        progress=False, log=None,
    )  # fmt: skip
    assert _max_diff(full, again) == 0.0


@pytest.mark.parametrize("bad", [-0.1, 1.0, 2.0])
def test_weight_average_decay_out_of_range(samples, bad):
    with pytest.raises(ConfigError, match="ema"):
        train(tiny_cfg(ema=bad), samples, None, progress=False, log=None)
