import pytest

from rposelib.cli import build_parser, main
from rposelib.errors import ConfigError
from rposelib.experiments.notebooks import execute_notebooks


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
