"""`rpose` answers at once: sub-commands listed from a table, their modules imported when chosen.

The speed itself is measured by ``rpose bench cli_startup`` (rposelib/benchmarks/cli_startup.py);
these tests check the contracts behind it.
"""

from __future__ import annotations

import argparse
import importlib
import json
import subprocess
import sys

import pytest

from rposelib.cli import COMMANDS, choices, main
from rposelib.cli import bench as cli_bench

#: Builds the parser(s) of ``sys.argv[1:]`` (help or a usage error), then reports the modules.
_PROBE = """
import contextlib, io, json, sys
from rposelib.cli import build_parser
p = build_parser()
out = io.StringIO()
with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
    try:
        p.parse_args(sys.argv[1:])
    except SystemExit:
        pass
heavy = [m for m in ("torch", "nbformat", "open3d", "rposelib.synth", "rposelib.benchmarks")
         if m in sys.modules]
print(json.dumps({"help": p.format_help(), "out": out.getvalue(), "heavy": heavy}))
"""


def _probe(*argv: str) -> dict:
    res = subprocess.run(
        [sys.executable, "-c", _PROBE, *argv], capture_output=True, text=True, check=True
    )
    return json.loads(res.stdout.splitlines()[-1])


def test_top_level_help_lists_every_command_and_imports_nothing_heavy():
    got = _probe("--help")
    words = " ".join(got["help"].split())  # a long name's help goes on the next line
    for name, (_, help_line) in COMMANDS.items():
        assert f" {name} {help_line}" in words, name
    assert got["out"] == got["help"]
    assert "torch" not in got["heavy"] and "nbformat" not in got["heavy"]
    assert got["heavy"] == []


@pytest.mark.parametrize("argv", [("run", "--help"), ("run", "--no-such-flag"), ("nope",)])
def test_run_help_and_usage_errors_import_nothing_heavy(argv):
    assert _probe(*argv)["heavy"] == []


@pytest.mark.parametrize("name", list(COMMANDS))
def test_every_command_parser_builds(name, capsys):
    with pytest.raises(SystemExit) as e:
        main([name, "--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith(f"usage: rpose {name}")


@pytest.mark.parametrize("name", list(COMMANDS))
def test_command_modules_register_on_any_parser(name):
    module = importlib.import_module(COMMANDS[name][0])
    p = argparse.ArgumentParser(prog="other")  # another program's parser
    module.register(p.add_subparsers(dest="command"))
    action = next(a for a in p._actions if a.dest == "command")
    assert set(action.choices) == {name}
    assert callable(action.choices[name].get_default("func"))


def test_choices_match_their_homes():
    from rposelib.datasets.shards import TINY_DATASETS
    from rposelib.pipeline import PIPELINE_SETTINGS, PIPELINE_VARIANTS
    from rposelib.pose2d.backends import BACKENDS
    from rposelib.runner import OUTPUTS
    from rposelib.synth.scene import PRESETS
    from rposelib.synth.sequence import SEQUENCE_PRESETS

    assert choices.PIPELINE_SETTINGS == tuple(PIPELINE_SETTINGS)
    assert choices.PIPELINE_VARIANTS == tuple(PIPELINE_VARIANTS)
    assert choices.CNN_BACKENDS == tuple(BACKENDS)
    assert choices.RUN_OUTPUTS == tuple(OUTPUTS)
    assert choices.SYNTH_PRESETS == tuple(sorted(PRESETS))
    assert choices.SEQUENCE_PRESETS == tuple(SEQUENCE_PRESETS)
    assert choices.TINY_DATASETS == tuple(TINY_DATASETS)


def test_bench_lists_every_library_benchmark_and_cli_startup():
    from rposelib.benchmarks import BENCHMARKS

    assert set(cli_bench.BENCHMARKS) == set(BENCHMARKS) | {"cli_startup"}
    assert len(set(cli_bench.BENCHMARKS)) == len(cli_bench.BENCHMARKS)


def test_cli_startup_benchmark_prints_its_table():
    from rposelib.benchmarks import cli_startup

    table = cli_startup.run(runs=1)
    rows = [ln for ln in table.splitlines() if ln.startswith("| `rpose")]
    assert len(rows) == len(cli_startup.COMMANDS) == 3
    assert all(row.rstrip(" |").endswith("none") for row in rows)  # no heavy module
