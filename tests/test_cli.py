from pathlib import Path

import pytest

from rposelib.cli import build_parser, main
from rposelib.errors import ConfigError
from rposelib.experiments.notebooks import execute_notebooks
from rposelib.experiments.regressors import DEFAULT_OUT


def test_help_lists_the_lead_commands(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    for cmd in ("reproduce", "notebooks", "bench"):
        assert cmd in out


def test_no_command_prints_help(capsys):
    assert main([]) == 2
    assert "usage: rpose" in capsys.readouterr().out


def test_parser_builds_every_registered_module():
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    expected = {"generate", "inspect", "train2d", "train3d", "evaluate", "reproduce", "notebooks"}
    assert expected | {"bench"} <= set(sub.choices)


def test_unknown_benchmark_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as e:
        main(["bench", "no_such_bench"])
    assert e.value.code == 2
    assert "unknown benchmark 'no_such_bench'" in capsys.readouterr().err


def test_unknown_notebook_prefix(tmp_path):
    with pytest.raises(ConfigError, match="starts with any of"):
        execute_notebooks(tmp_path, only=["99"])


@pytest.mark.parametrize("command", ["train2d", "train3d"])
@pytest.mark.parametrize("device", ["gpu0", "cuda:7"])
def test_training_on_a_missing_device_is_a_clear_error(tmp_path, capsys, command, device):
    import torch

    if device.startswith("cuda") and torch.cuda.device_count() > 7:
        pytest.skip("this machine has that GPU")
    argv = [command, "--device", device, "--out", str(tmp_path / "out")]
    if command == "train2d":
        argv += ["--synth", "itop:2"]
    with pytest.raises(SystemExit) as e:  # --device is checked when parsed: a usage error
        main(argv)
    assert e.value.code == 2
    msg = capsys.readouterr().err
    assert repr(device) in msg and len([ln for ln in msg.splitlines() if "error:" in ln]) == 1
    assert not (tmp_path / "out").exists()  # nothing made before the check


def test_a_notebook_that_times_out_runs_once_more(tmp_path, monkeypatch, capsys):
    import nbclient
    from nbclient.exceptions import CellTimeoutError

    calls = []

    def flaky(self, **kw):
        calls.append(1)
        if len(calls) == 1:
            raise CellTimeoutError("A cell timed out while it was being executed")
        return self.nb

    monkeypatch.setattr(nbclient.NotebookClient, "execute", flaky)
    res = execute_notebooks(tmp_path, smoke=True, only=["00"])
    assert len(calls) == 2
    assert res[0][2] == "ok (second try: CellTimeoutError)"
    assert (tmp_path / res[0][0]).is_file()
    assert "running it again" in capsys.readouterr().out


def test_a_notebook_that_times_out_twice_is_reported(tmp_path, monkeypatch):
    import nbclient
    from nbclient.exceptions import CellTimeoutError

    def hangs(self, **kw):
        raise CellTimeoutError("A cell timed out while it was being executed")

    monkeypatch.setattr(nbclient.NotebookClient, "execute", hangs)
    res = execute_notebooks(tmp_path, smoke=True, only=["00"])
    assert res[0][2].startswith("CellTimeoutError")


def test_training_and_generate_arguments_parse_to_checked_values(tmp_path):
    p = build_parser()
    a = p.parse_args(["train2d", "--synth", "itop:2,panoptic:1", "--data", "itop_train#frames=2",
                      "--out", str(tmp_path / "new" / "m.pt"), "--ema", "0.999", "--lr", "1e-4",
                      "--canvas", "64x80"])  # fmt: skip
    assert a.out == tmp_path / "new" / "m.pt" and a.canvas == (64, 80) and a.lr == 1e-4
    assert a.data == ["itop_train#frames=2"] and a.synth == "itop:2,panoptic:1"
    assert a.device == "cpu" and a.threads == 2 and a.cache is None and a.workers == 1
    # realistic presets labelled in another joint definition (the stage-10 MPM's mix)
    mix, model = "itop_v2:3,panoptic_v2@itop:2", str(tmp_path / "m.pt")
    w = p.parse_args(["train2d", "--synth", "itop:2", "--out", model, "--workers", "0"])
    assert w.workers == 0  # one per CPU core
    assert p.parse_args(["train2d", "--synth", mix, "--out", model]).synth == mix
    t = p.parse_args(["train3d", "--variant", "rpose", "all", "--n-train", "10"])
    assert Path(t.out) == Path(DEFAULT_OUT) and t.variant == ["rpose", "all"] and t.n_train == 10
    assert t.keypoints == "auto" and t.threads == 1 and t.max_gap is None
    g = p.parse_args(["generate", "--preset", "itop", "--frames", "3", "--out", str(tmp_path),
                      "--resume", "--workers", "0"])  # fmt: skip
    assert g.resume and not g.overwrite and g.workers == 0 and g.out == tmp_path
    for bad in (["generate", "--preset", "itop", "--frames", "3", "--out", str(tmp_path),
                 "--resume", "--overwrite"],
                ["train3d", "--n-train", "0"],
                ["train2d", "--synth", "itop:2", "--out", str(tmp_path)],
                ["train2d", "--synth", "itop@panoptic:2", "--out", model],
                ["train2d", "--synth", "itop_v2@nope:2", "--out", model],
                ["train2d", "--synth", "itop:2", "--out", model, "--workers", "-1"]):  # fmt: skip
        with pytest.raises(SystemExit) as e:
            p.parse_args(bad)
        assert e.value.code == 2
