"""`rpose train3d` / `rpose evaluate` argument handling and checkpoint folders."""

from __future__ import annotations

import argparse

import numpy as np
import pytest
import torch

from rposelib.cli.train3d import _lift_options_of, _variants, register
from rposelib.errors import ConfigError
from rposelib.pose3d.prior import LimbPrior
from rposelib.pose3d.regressor import (
    build_regressor,
    fit_standardizer,
    load_regressor,
    load_variants,
    save_regressor,
)
from rposelib.skeleton import NUM_JOINTS

torch.set_num_threads(1)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser()
    register(p.add_subparsers(dest="command"))
    return p


def test_parsers() -> None:
    a = _parser().parse_args(["train3d", "--variant", "rpose", "creg", "--paper", "--epochs", "3"])
    assert a.variant == ["rpose", "creg"] and a.paper and a.epochs == 3 and callable(a.func)
    e = _parser().parse_args(["evaluate", "--tiny", "--keypoints", "gt"])
    assert e.tiny and e.keypoints == "gt" and e.setting == "compact"
    assert _variants(["all"]) == ("rpose", "rpose_conf", "rpose_noprior", "creg")
    assert _variants(["creg", "creg"]) == ("creg",)
    with pytest.raises(ConfigError, match="nope"):
        _variants(["nope"])


def test_load_variants_and_ship(tmp_path) -> None:
    rng = np.random.default_rng(0)
    t = (rng.normal(size=(40, NUM_JOINTS, 3)) * 0.3 + [0, 0, 3]).astype(np.float32)
    src = tmp_path / "src"
    for v in ("rpose", "creg"):
        m = build_regressor(
            v,
            width=16,
            num_blocks=1,
            seed=0,
            zero_init=False,
            stats=fit_standardizer(t + 0.05, t, shared=v != "creg"),
        )
        save_regressor(
            src / f"compact-{v}.pt",
            m,
            trained_on={"source": "noisy_gt2d"},
            extra={"history": [{"epoch": 1}], "optimizer": {"state": {}}},
        )
    LimbPrior.fit(t).save(src / "prior.npz")
    models, infos = load_variants(src)
    assert set(models) == {"rpose", "creg"} and infos["rpose"]["source"] == "noisy_gt2d"
    args = _parser().parse_args(
        ["ship-regressors", "--src", str(src), "--dst", str(tmp_path / "dst")]
    )
    assert args.func(args) == 0
    shipped, ck = load_regressor(tmp_path / "dst" / "itop_rpose.pt", return_checkpoint=True)
    assert "optimizer" not in ck["extra"] and ck["extra"]["stored_half"]
    assert set(load_variants(tmp_path / "dst", "itop")[0]) == {"rpose", "creg"}
    np.testing.assert_allclose(shipped.predict(t), models["rpose"].predict(t), atol=2e-3)


def test_max_gap_argument_and_recorded_lift_options() -> None:
    assert _parser().parse_args(["train3d"]).max_gap is None
    assert _parser().parse_args(["train3d", "--max-gap", "0.7"]).max_gap == 0.7
    assert lift_options_from_args(None) is None  # the library default
    assert lift_options_from_args(0.0) == {}  # off: the paper's plain lifting
    assert lift_options_from_args(0.7) == {"max_gap": 0.7}
    with pytest.raises(ConfigError, match="-0.5"):
        lift_options_from_args(-0.5)
    # evaluation lifts as the regressors were trained; old checkpoints recorded nothing
    assert _lift_options_of({"rpose": {}, "creg": {"source": "x"}}) == {}
    same = {"lift_options": {"max_gap": 0.5}}
    assert _lift_options_of({"rpose": same, "creg": dict(same)}) == {"max_gap": 0.5}
    with pytest.raises(ConfigError, match="different options"):
        _lift_options_of({"rpose": same, "creg": {}})
