"""Fine-tuning on real labelled frames: reader specs, the mapped UTD-MHAD file, train3d --init."""

from __future__ import annotations

import numpy as np
import pytest
from support.real import write_utd_npz

from rposelib.benchmarks import finetune_real
from rposelib.cli import main as rpose
from rposelib.datasets.shards import frames_from_spec
from rposelib.datasets.utd import is_mapped_npz, load_mapped_npz
from rposelib.errors import ConfigError, DataFormatError
from rposelib.experiments.regressors import finetune_regressors, regressor_files
from rposelib.pose3d.regressor import load_regressor
from rposelib.synth import generate


@pytest.fixture(scope="module")
def utd_file(tmp_path_factory):
    folder = tmp_path_factory.mktemp("real")
    frames = generate("itop", 8, seed=52)
    return write_utd_npz(folder, frames), frames


def test_the_mapped_file_reads_back_as_frames(utd_file) -> None:
    path, frames = utd_file
    assert is_mapped_npz(path)
    got = load_mapped_npz(path)
    assert len(got) == 8
    np.testing.assert_allclose(got[0].people[0].joints3d, frames[0].people[0].joints3d, atol=1e-6)
    np.testing.assert_allclose(got[0].depth, np.rint(frames[0].depth * 1000) / 1000, atol=1e-6)
    assert got[1].meta["subject"] == 4 and got[1].meta["id"] == "a1_s4_t1:2"
    assert got[0].people[0].joints2d.shape == (15, 2) and got[0].people[0].mask.any()
    assert [f.meta["subject"] for f in load_mapped_npz(path, subjects=[3])] == [3] * 4


def test_a_damaged_mapped_file_names_what_is_wrong(tmp_path) -> None:
    bad = tmp_path / "utd_mhad_s1-4.npz"
    np.savez(
        bad,
        depth_mm=np.zeros((2, 240, 320), np.uint16),
        joints3d=np.zeros((2, 15, 3)),
        frame=np.array(["a1_s1_t1:1", "oops"]),
    )
    with pytest.raises(DataFormatError, match=r"frame\[1\] = 'oops'"):
        load_mapped_npz(bad)
    np.savez(
        bad,
        depth_mm=np.zeros((2, 24, 32), np.uint16),
        joints3d=np.zeros((2, 15, 3)),
        frame=np.array(["a1_s1_t1:1", "a1_s1_t1:2"]),
    )
    with pytest.raises(DataFormatError, match="depth_mm has shape"):
        load_mapped_npz(bad)


def test_specs_filter_subjects_and_frames(utd_file, tmp_path) -> None:
    path, _ = utd_file
    assert len(frames_from_spec(str(path))) == 8
    four = frames_from_spec(f"{path}#subjects=4")
    assert {f.meta["subject"] for f in four} == {4}
    two = frames_from_spec(f"{path}#subjects=3,4&frames=2")
    assert [f.meta["id"] for f in two] == ["a1_s3_t1:1", "a1_s4_t1:8"]  # spread evenly
    with pytest.raises(ConfigError, match="bad filter"):
        frames_from_spec(f"{path}#subject=3")
    with pytest.raises(ConfigError, match="holds 8 frames"):
        frames_from_spec(f"{path}#frames=9")
    with pytest.raises(ConfigError, match="UTD-MHAD sources only"):
        frames_from_spec("itop_test#subjects=1")
    assert len(frames_from_spec("itop_test#frames=3")) == 3


def test_finetuning_starts_from_the_init_and_keeps_its_standardisation(utd_file, tmp_path) -> None:
    path, _ = utd_file
    paths, _ = regressor_files("data/regressor", "itop")
    base = load_regressor(paths["rpose"], variant="rpose")
    out = finetune_regressors(
        "data/regressor", [str(path)], variants=("rpose",), epochs=2, out=tmp_path / "ft"
    )
    tuned, ck = load_regressor(out["rpose"], variant="rpose", return_checkpoint=True)
    for name in ("in_mean", "in_std", "out_mean", "out_std"):
        np.testing.assert_array_equal(getattr(base.stats(), name), getattr(tuned.stats(), name))
    moved = [
        (x - y).abs().max().item()
        for x, y in zip(base.state_dict().values(), tuned.state_dict().values(), strict=True)
        if x.is_floating_point()
    ]
    assert max(moved) > 0  # it trained
    assert ck["trained_on"]["finetuned_from"].endswith("itop_rpose.pt")
    assert ck["trained_on"]["finetune_frames"] == 8
    assert (tmp_path / "ft" / "prior.npz").is_file()
    with pytest.raises(ConfigError, match="no regressor checkpoints"):
        finetune_regressors(tmp_path, [str(path)])


def test_train3d_init_on_the_command_line(utd_file, tmp_path, capsys) -> None:
    path, _ = utd_file
    code = rpose(
        [
            "train3d",
            "--init",
            "data/regressor",
            "--variant",
            "creg",
            "--data",
            f"{path}#frames=4",
            "--epochs",
            "1",
            "--out",
            str(tmp_path / "cli"),
        ]
    )
    assert code == 0 and (tmp_path / "cli" / "compact-creg.pt").is_file()
    assert "fine-tuned 1 epochs on" in capsys.readouterr().out
    assert rpose(["train3d", "--data", str(path)]) != 0  # --data without --init


def test_the_learning_curve_fine_tunes_both_stages(tmp_path) -> None:
    path = write_utd_npz(tmp_path, generate("itop", 12, seed=53), subjects=(1, 2, 3, 4))
    table = finetune_real.run(real=path.parent, sizes=(0, 4), steps=2, out=tmp_path / "lc")
    rows = [r for r in table.splitlines() if r.startswith("| 0 |") or r.startswith("| 4 |")]
    assert len(rows) == 2
    for r in rows:
        cells = [c.strip() for c in r.strip("|").split("|")]
        assert 0 <= float(cells[1]) <= 100 and 0 <= float(cells[2]) <= 100
    assert (tmp_path / "lc" / "mpm_utd4.pt").is_file()
    assert (tmp_path / "lc" / "regressor_utd4" / "compact-rpose.pt").is_file()
    assert "no utd_mhad_s1-4.npz" in finetune_real.run(real=tmp_path / "none")
