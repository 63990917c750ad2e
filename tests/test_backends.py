"""Inference backends of the 2D CNN: same maps as eager, flip test, fallbacks, export, threads."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
import torch

from rposelib.cli import main
from rposelib.config import inference_threads
from rposelib.errors import ConfigError, RposeError
from rposelib.pose2d import backends
from rposelib.pose2d.backends import (
    BackendUnavailableError,
    available_backends,
    make_backend,
    onnx_session_options,
    onnxruntime_installed,
    resolve_backend,
)
from rposelib.pose2d.detector import Detector
from rposelib.pose2d.models import build_model
from rposelib.synth import generate

HAS_ORT = onnxruntime_installed()
needs_ort = pytest.mark.skipif(not HAS_ORT, reason="onnxruntime is not installed")
FAST = ["channels_last", "traced", pytest.param("onnx", marks=needs_ort)]


@pytest.fixture(scope="module", autouse=True)
def _cache_dir(tmp_path_factory):
    """Exported graphs go to a temporary cache, not the user's."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("RPOSE_CACHE_DIR", str(tmp_path_factory.mktemp("cache")))
        yield


@pytest.fixture(scope="module")
def frames():
    """Synthetic frames of both sensors: 2 ITOP-like (1 person), 2 Panoptic-like (3 people)."""
    return {
        "itop": generate("itop", 2, 41, people=(1, 1)),
        "panoptic": generate("panoptic", 2, 42, people=(3, 3)),
    }


@pytest.fixture(scope="module")
def eager():
    return Detector.from_checkpoint(backend="eager")


@pytest.mark.parametrize("backend", FAST)
@pytest.mark.parametrize("preset", ["itop", "panoptic"])
def test_shipped_detector_maps_and_keypoints_equal_eager(backend, preset, frames, eager):
    det = Detector.from_checkpoint(backend=backend)
    assert det.backend == backend and det.flip_test  # the shipped MPM uses the flip test
    depth = np.stack([f.depth for f in frames[preset]])
    for a, b in zip(det.predict_maps(depth), eager.predict_maps(depth), strict=True):
        assert a.shape == b.shape and a.dtype == np.float32
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-5)
    got, ref = det(depth), eager(depth)
    assert [len(k) for k in got] == [len(k) for k in ref] and sum(map(len, ref)) > 0
    for a, b in zip(got, ref, strict=True):
        # pixel coordinates up to 512: float32 carries ~3e-5 px there
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-4)


@pytest.mark.parametrize("backend", FAST)
@pytest.mark.parametrize("flip", [False, True])
def test_batches_odd_sizes_and_padding_like_eager(backend, flip):
    """Odd sizes (padding for the flip and the model), several chunks, HG's multiple of 64."""
    rng = np.random.default_rng(3)
    x = rng.uniform(0.5, 5.0, (3, 70, 90)).astype(np.float32)
    x[:, :5] = 0.0
    tiny_hg = dict(num_stacks=1, stem_channels=8, inter_channels=8, hg_channels=8, depth=2)
    for model in (build_model("mpm", seed=1, num_stages=2), build_model("hg", seed=1, **tiny_hg)):
        ref = Detector(model, input_scale=0.7, batch_size=2, flip_test=flip)
        det = Detector(model, input_scale=0.7, batch_size=2, flip_test=flip, backend=backend)
        for a, b in zip(det.predict_maps(x), ref.predict_maps(x), strict=True):
            assert a.shape == b.shape
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-5)


@needs_ort
@pytest.mark.parametrize("threads", [1, 2, 3])
def test_onnx_batch_split_across_sessions_equals_one_session(threads):
    """A batch cut into ``threads`` chunks on single-threaded sessions gives one session's maps."""
    rng = np.random.default_rng(5)
    model = build_model("mpm", seed=2, num_stages=2)
    one = make_backend("onnx", model, torch.device("cpu"), 1)
    split = make_backend("onnx", model, torch.device("cpu"), threads)
    for n in (1, 2, 3, 5):
        x = rng.uniform(0.5, 5.0, (n, 1, 48, 64)).astype(np.float32)
        ref = [one(x[i : i + 1]) for i in range(n)]
        hm, pf = split(x)
        assert hm.shape[0] == pf.shape[0] == n
        for i, (rh, rp) in enumerate(ref):
            np.testing.assert_allclose(hm[i : i + 1], rh, rtol=0, atol=1e-6)
            np.testing.assert_allclose(pf[i : i + 1], rp, rtol=0, atol=1e-6)


def test_auto_is_the_fastest_installed_and_detector_default_is_eager():
    assert Detector(build_model("mpm", seed=0)).backend == "eager"
    assert resolve_backend("auto") == ("onnx" if HAS_ORT else "traced")
    assert resolve_backend("auto", "cuda") == "eager"
    assert available_backends()[-1] == "eager"
    with pytest.raises(ConfigError, match="unknown backend"):
        Detector(build_model("mpm", seed=0), backend="tensorrt")
    with pytest.raises(ConfigError, match="CPU only"):
        resolve_backend("traced", "cuda")


def test_missing_onnxruntime_gives_the_install_hint_and_auto_falls_back(monkeypatch):
    monkeypatch.setitem(sys.modules, "onnxruntime", None)  # import onnxruntime -> ImportError
    assert not onnxruntime_installed()
    assert resolve_backend("auto") == "traced"
    assert Detector.from_checkpoint().backend == "traced"
    with pytest.raises(BackendUnavailableError, match=r"pip install 'rposelib\[onnx\]'") as err:
        Detector.from_checkpoint(backend="onnx")
    assert isinstance(err.value, RposeError)


def test_set_backend_follows_new_weights():
    model = build_model("mpm", seed=0, num_stages=1)
    det = Detector(model, backend="channels_last")
    x = np.random.default_rng(0).uniform(0.5, 4, (1, 40, 48)).astype(np.float32)
    before = det.predict_maps(x)[0]
    model.load_state_dict(build_model("mpm", seed=5, num_stages=1).state_dict())
    np.testing.assert_array_equal(det.predict_maps(x)[0], before)  # the snapshot
    det.set_backend("channels_last")
    np.testing.assert_allclose(det.predict_maps(x)[0], det._eager_maps(x)[0], atol=1e-5)


@needs_ort
def test_rpose_export_onnx(tmp_path, capsys):
    import onnx  # the onnx extra, installed with onnxruntime

    out = tmp_path / "mpm.onnx"
    assert main(["export", "--onnx", str(out)]) == 0
    text = capsys.readouterr().out
    assert "wrote" in text and "difference from eager" in text
    diff = float(text.rsplit("eager ", 1)[1].split()[0].rstrip(";"))
    assert diff < 1e-5
    proto = onnx.load(str(out))
    meta = {p.key: p.value for p in proto.metadata_props}
    assert {"input_scale", "flip_test", "grouping", "stride"} <= set(meta)
    dims = [d.dim_param for d in proto.graph.input[0].type.tensor_type.shape.dim]
    assert dims == ["batch", "", "height", "width"]


@needs_ort
def test_onnx_session_threads_and_wait_policy(monkeypatch):
    monkeypatch.delenv("RPOSE_THREADS", raising=False)
    monkeypatch.delenv("OMP_WAIT_POLICY", raising=False)
    so = onnx_session_options()
    assert so.intra_op_num_threads == inference_threads() == min(2, os.cpu_count() or 1)
    assert so.get_session_config_entry("session.intra_op.allow_spinning") == "0"
    monkeypatch.setenv("RPOSE_THREADS", "2")
    monkeypatch.setenv("OMP_WAIT_POLICY", "active")
    so = onnx_session_options()
    assert so.intra_op_num_threads == 2
    assert so.get_session_config_entry("session.intra_op.allow_spinning") == "1"
    monkeypatch.setenv("RPOSE_THREADS", "zero")
    with pytest.raises(ConfigError, match="RPOSE_THREADS"):
        inference_threads()


def test_import_sets_a_passive_wait_policy_unless_set():
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    code = "import os, rposelib; print(os.environ['OMP_WAIT_POLICY'])"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.stdout.strip() == "PASSIVE"
    env["OMP_WAIT_POLICY"] = "ACTIVE"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.stdout.strip() == "ACTIVE"


@needs_ort
def test_onnx_warns_once_when_torch_came_first_with_spinning_threads():
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    run = (
        "import warnings, numpy as np\n"
        "warnings.simplefilter('always')\n"
        "{first}\n"
        "from rposelib.pose2d.detector import Detector\n"
        "with warnings.catch_warnings(record=True) as w:\n"
        "    warnings.simplefilter('always')\n"
        "    Detector.from_checkpoint(backend='onnx').predict_maps(np.ones((1, 240, 320), 'f4'))\n"
        "    Detector.from_checkpoint(backend='onnx').predict_maps(np.ones((1, 240, 320), 'f4'))\n"
        "print(sum('OpenMP threads spin' in str(x.message) for x in w))"
    )
    for first, expected in (("import torch, rposelib", "1"), ("import rposelib, torch", "0")):
        code = run.format(first=first)
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
        assert out.stdout.strip() == expected, out.stderr[-2000:]


def test_export_cache_key_changes_with_the_weights():
    a = build_model("mpm", seed=0, num_stages=1)
    b = build_model("mpm", seed=1, num_stages=1)
    assert backends._model_key(a) != backends._model_key(b)
    assert backends._model_key(a) == backends._model_key(build_model("mpm", seed=0, num_stages=1))
