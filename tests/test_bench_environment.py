"""Environment defaults are set in one place, where a run starts, not when a module is imported."""

from __future__ import annotations

import ast
import os
from pathlib import Path
from types import SimpleNamespace

from rposelib import config
from rposelib.benchmarks import BENCHMARKS, run_benchmark

BENCHMARK_DIR = Path(__file__).resolve().parents[1] / "rposelib" / "benchmarks"


def _module_level_environ_writes(path: Path) -> list[int]:
    """Lines of the statements outside functions and classes of ``path`` that name os.environ."""
    tree = ast.parse(path.read_text())
    lines = []
    for node in tree.body:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            continue
        for sub in ast.walk(node):
            if isinstance(sub, ast.Attribute) and sub.attr in ("environ", "putenv"):
                lines.append(node.lineno)
                break
    return lines


def test_no_benchmark_sets_the_environment_when_imported():
    found = {
        p.name: lines
        for p in sorted(BENCHMARK_DIR.glob("*.py"))
        if (lines := _module_level_environ_writes(p))
    }
    assert not found, f"benchmarks touch os.environ at import time (file: lines): {found}"


def test_environment_defaults_fill_only_what_is_unset(monkeypatch):
    assert config.ENVIRONMENT_DEFAULTS["OPEN3D_DISABLE_WEB_VISUALIZER"] == "true"
    for name in config.ENVIRONMENT_DEFAULTS:
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("OPEN3D_DISABLE_WEB_VISUALIZER", "false")  # the user's choice stays
    config.set_environment_defaults()
    assert os.environ["OPEN3D_DISABLE_WEB_VISUALIZER"] == "false"
    monkeypatch.delenv("OPEN3D_DISABLE_WEB_VISUALIZER")
    config.set_environment_defaults()
    for name, value in config.ENVIRONMENT_DEFAULTS.items():
        assert os.environ[name] == value


def test_run_benchmark_sets_the_defaults_before_the_run(monkeypatch):
    seen = {}

    def run(quick: bool = False) -> str:
        seen.update({n: os.environ.get(n) for n in config.ENVIRONMENT_DEFAULTS}, quick=quick)
        return "| table |"

    for name in config.ENVIRONMENT_DEFAULTS:
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setitem(BENCHMARKS, "fake", SimpleNamespace(run=run))
    assert run_benchmark("fake", quick=True) == "| table |"
    assert seen == {**config.ENVIRONMENT_DEFAULTS, "quick": True}
