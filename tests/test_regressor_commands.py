"""`rpose train3d` / `rpose evaluate` argument handling and checkpoint folders."""

from __future__ import annotations

import argparse

import numpy as np
import pytest
import torch

from rposelib.checkpoints import load_checkpoint
from rposelib.cli import evaluate, ship_regressors, train3d
from rposelib.cli.train3d import max_gap_arg
from rposelib.errors import ConfigError
from rposelib.experiments.regressors import lift_options_of, select_variants
from rposelib.pose3d.lifting import LiftOptions
from rposelib.pose3d.prior import LimbPrior
from rposelib.pose3d.regressor import (
    build_regressor,
    fit_standardizer,
    load_regressor,
    load_variants,
    save_regressor,
)
from rposelib.skeleton import NUM_JOINTS


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser()
    sub = p.add_subparsers(dest="command")
    for module in (train3d, evaluate, ship_regressors):
        module.register(sub)
    return p


def test_parsers() -> None:
    a = _parser().parse_args(["train3d", "--variant", "rpose", "creg", "--paper", "--epochs", "3"])
    assert a.variant == ["rpose", "creg"] and a.paper and a.epochs == 3 and callable(a.func)
    e = _parser().parse_args(["evaluate", "--tiny", "--keypoints", "gt"])
    assert e.tiny and e.keypoints == "gt" and e.setting == "compact"
    assert select_variants(["all"]) == ("rpose", "rpose_conf", "rpose_noprior", "creg")
    assert select_variants(["creg", "creg"]) == ("creg",)
    with pytest.raises(ConfigError, match="nope"):
        select_variants(["nope"])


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
    assert "optimizer" not in ck["extra"] and ck["extra"]["stored_int8"]
    raw = load_checkpoint(tmp_path / "dst" / "itop_rpose.pt")["state_dict"]
    assert raw["inp.weight"].dtype == torch.uint8 and "inp.weight.int8_shape" in raw  # packed
    assert raw["inp.bias"].dtype == torch.float32
    assert set(load_variants(tmp_path / "dst", "itop")[0]) == {"rpose", "creg"}
    np.testing.assert_allclose(shipped.predict(t), models["rpose"].predict(t), atol=5e-3)
    args = _parser().parse_args(
        ["ship-regressors", "--src", str(src), "--dst", str(tmp_path / "f16")]
        + ["--precision", "float16"]
    )
    assert args.func(args) == 0
    half, ck = load_regressor(tmp_path / "f16" / "itop_rpose.pt", return_checkpoint=True)
    assert ck["extra"]["stored_half"] and "stored_int8" not in ck["extra"]
    np.testing.assert_allclose(half.predict(t), models["rpose"].predict(t), atol=2e-3)
    with pytest.raises(SystemExit) as e:
        _parser().parse_args(["ship-regressors", "--src", str(src), "--precision", "int4"])
    assert e.value.code == 2


def test_max_gap_argument_and_recorded_lift_options() -> None:
    assert _parser().parse_args(["train3d"]).max_gap is None
    assert _parser().parse_args(["train3d", "--max-gap", "0.7"]).max_gap == LiftOptions(max_gap=0.7)
    assert max_gap_arg("off") == LiftOptions.plain()  # the paper's plain lifting
    for bad in ("0", "-0.5", "x"):
        with pytest.raises(argparse.ArgumentTypeError, match="--max-gap"):
            max_gap_arg(bad)
    # evaluation lifts as the regressors were trained; old checkpoints recorded nothing
    assert lift_options_of({"rpose": {}, "creg": {"source": "x"}}) == LiftOptions.plain()
    same = {"lift_options": {"max_gap": 0.5}}
    assert lift_options_of({"rpose": same, "creg": dict(same)}) == LiftOptions()
    full = {"lift_options": LiftOptions().as_kwargs()}
    assert lift_options_of({"rpose": same, "creg": full}) == LiftOptions()
    with pytest.raises(ConfigError, match="different options"):
        lift_options_of({"rpose": same, "creg": {}})


def test_train3d_lifts_with_the_prior_it_is_given(tmp_path) -> None:
    from rposelib.config import DATA_DIR  # only this test reads the shipped priors
    from rposelib.experiments.regressors import train_synthetic_regressors  # trains (smoke)
    from rposelib.pose3d.pairs import prior_fingerprint  # the pair cache's own key

    args = _parser().parse_args(["train3d", "--prior", str(DATA_DIR / "prior/panoptic_synth.npz")])
    given = LimbPrior.load(args.prior)
    assert prior_fingerprint(given) != prior_fingerprint(
        LimbPrior.load(DATA_DIR / "prior/itop_synth.npz")
    )
    train_synthetic_regressors(
        ["rpose"],
        preset="itop",
        keypoints="gt",
        prior=args.prior,
        n_train=20,
        smoke=True,
        cache=tmp_path / "pairs",
        out=tmp_path / "out",
    )
    used = LimbPrior.load(tmp_path / "out" / "prior.npz")
    assert prior_fingerprint(used) == prior_fingerprint(given)
    with pytest.raises(SystemExit):  # argparse refuses a prior file that is not there
        _parser().parse_args(["train3d", "--prior", str(tmp_path / "missing.npz")])


def test_train3d_pools_the_training_frames_of_a_mix(tmp_path) -> None:
    from rposelib.checkpoints import load_checkpoint
    from rposelib.errors import ConfigError
    from rposelib.experiments.regressors import check_mix, train_synthetic_regressors  # trains

    args = _parser().parse_args(["train3d", "--preset", "itop_v2", "--mix", "itop:30"])
    assert args.mix == [("itop", 30)]
    for bad in ("itop", "itop:0", "bogus:5", "itop:x"):
        with pytest.raises(SystemExit):
            _parser().parse_args(["train3d", "--mix", bad])
    for bad in ([("itop", 5)], [("panoptic", 5), ("panoptic", 6)], [("panoptic", True)]):
        with pytest.raises(ConfigError, match="mix entry"):
            check_mix(bad, "itop")
    with pytest.raises(ConfigError, match="one joint definition"):
        check_mix([("panoptic_v2", 5)], "itop")
    kw = dict(preset="itop", keypoints="gt", n_train=20, smoke=True, cache=tmp_path / "pairs")
    train_synthetic_regressors(["rpose"], out=tmp_path / "plain", **kw)
    train_synthetic_regressors(["rpose"], out=tmp_path / "mix", mix=[("itop_v2", 9)], **kw)
    plain = load_checkpoint(tmp_path / "plain" / "compact-smoke-rpose.pt")["trained_on"]
    mixed = load_checkpoint(tmp_path / "mix" / "compact-smoke-rpose.pt")["trained_on"]
    assert "mix" not in plain and mixed["mix"] == [["itop_v2", 9]]
    assert mixed["n_train_pairs"] > plain["n_train_pairs"]  # the mix preset's people were added
    # resuming into the plain run's folder with a mix trains again: the data differ
    train_synthetic_regressors(["rpose"], out=tmp_path / "plain", mix=[("itop_v2", 9)], **kw)
    again = load_checkpoint(tmp_path / "plain" / "compact-smoke-rpose.pt")["trained_on"]
    assert again["mix"] == [["itop_v2", 9]] and again["data_key"] == mixed["data_key"]


def test_evaluate_a_realistic_preset_with_the_shipped_regressors_of_its_setting(tmp_path) -> None:
    from rposelib.experiments.regressors import (
        evaluate_regressors,  # evaluates (tiny set)
        shipped_setting,
    )

    assert shipped_setting("itop_v2") == "itop" and shipped_setting("panoptic") == "panoptic"
    assert shipped_setting("panoptic_v2") == "panoptic_v2"  # its own, Panoptic's joints
    text = evaluate_regressors(preset="itop_v2", keypoints="gt", tiny=True, cache=tmp_path)
    assert "embedded tiny itop_v2_test" not in text
    assert "itop_test" in text and "data/regressor" in text
    # no tiny set is labelled with Panoptic's joint definitions: refused, not misscored
    with pytest.raises(ConfigError, match="panoptic_v2 regressors' joints"):
        evaluate_regressors(preset="panoptic_v2", keypoints="gt", tiny=True, cache=tmp_path)
