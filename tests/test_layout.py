"""The package's layering, read from its own import statements (README's map of the code).

* every module imports only from its own floor or below, so no import runs back up
  and no two modules import each other in a circle;
* the inference path never imports, directly or through other modules, the metrics,
  the synthetic generator, training code (the 2D grouping search included),
  experiments, benchmarks or the command line;
* imports sit at the top of a module, unless a comment beside them says why;
* nothing imports the command line, and nothing in the package imports ``tests/``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "rposelib"

#: Floors, ground first; a module of floor k may import floors 0..k.
FLOORS: list[tuple[str, ...]] = [
    ("rposelib.errors", "rposelib.skeleton"),
    ("rposelib.config", "rposelib.distributed", "rposelib.camera", "rposelib.checkpoints"),
    ("rposelib.frames",),
    ("rposelib.metrics", "rposelib.synth", "rposelib.datasets"),
    ("rposelib.testing", "rposelib.pose2d"),
    ("rposelib.pose3d",),
    ("rposelib.pipeline",),
    ("rposelib.viz", "rposelib.experiments", "rposelib.runner"),
    ("rposelib.benchmarks",),
    ("rposelib.cli",),
]

#: The inference path and what it must never import.
INFERENCE = (
    "rposelib.pose2d.base",
    "rposelib.pose2d.models",
    "rposelib.pose2d.mpm",
    "rposelib.pose2d.rpm",
    "rposelib.pose2d.hourglass",
    "rposelib.pose2d.backends",
    "rposelib.pose2d.grouping",
    "rposelib.pose2d.detector",
    "rposelib.pose3d.lifting",
    "rposelib.pose3d.people",
    "rposelib.pose3d.prior",
    "rposelib.pose3d.regressor",
    "rposelib.pose3d.person_score",
    "rposelib.pose3d.tracking",
    "rposelib.pipeline",
)
NOT_FOR_INFERENCE = (
    "rposelib.metrics",
    "rposelib.synth",
    "rposelib.pose2d.train",
    "rposelib.pose2d.tuning",
    "rposelib.pose3d.train",
    "rposelib.pose3d.pairs",
    "rposelib.experiments",
    "rposelib.testing",
    "rposelib.benchmarks",
    "rposelib.cli",
)
#: (importer, imported) pairs allowed in spite of NOT_FOR_INFERENCE, each with why (none
#: now: scoring the pipeline, which needs the metrics, lives in rposelib.experiments.evaluation).
INFERENCE_EXCEPTIONS: dict[tuple[str, str], str] = {}


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


MODULES = _modules()


def _module_level(tree: ast.Module) -> set[int]:
    """Ids of the statements outside every function and class (``if`` / ``try`` included)."""
    ids: set[int] = set()
    todo: list[ast.AST] = list(tree.body)
    while todo:
        node = todo.pop()
        ids.add(id(node))
        if not isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            todo.extend(ast.iter_child_nodes(node))
    return ids


def _imports(path: Path) -> list[tuple[str, ast.stmt, bool]]:
    """(imported rposelib module, statement, at module level) for every import of ``path``."""
    tree = ast.parse(path.read_text())
    top = _module_level(tree)
    out = []
    for node in ast.walk(tree):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
            # `from rposelib.cli import bench` imports the module rposelib.cli.bench
            names += [f"{node.module}.{a.name}" for a in node.names]
        for name in names:
            if name.split(".")[0] in ("rposelib", "tests", "support"):
                while name not in MODULES and "." in name and name.split(".")[0] == "rposelib":
                    name = name.rsplit(".", 1)[0]
                out.append((name, node, id(node) in top))
    return out


def _floor(module: str) -> int:
    for k, floor in enumerate(FLOORS):
        if any(module == m or module.startswith(m + ".") for m in floor):
            return k
    raise AssertionError(f"{module} is on no floor of tests/test_layout.py: add it")


def test_every_module_is_on_a_floor() -> None:
    for name in MODULES:
        if name != "rposelib":
            _floor(name)


@pytest.mark.parametrize("module", sorted(MODULES), ids=str)
def test_imports_stay_on_their_floor_or_below(module: str) -> None:
    if module == "rposelib":
        return
    for target, node, _ in _imports(MODULES[module]):
        assert not target.startswith(("tests", "support")), (
            f"{module} (line {node.lineno}) imports test code {target}"
        )
        if target == "rposelib" or target == module:
            continue
        assert _floor(target) <= _floor(module), (
            f"{module} (floor {_floor(module)}, line {node.lineno}) imports {target} "
            f"(floor {_floor(target)}): an import back up"
        )
        if not module.startswith("rposelib.cli"):
            assert not target.startswith("rposelib.cli"), f"{module} imports the CLI"


def test_no_import_circle() -> None:
    graph = {
        m: {t for t, _, _ in _imports(p) if t in MODULES and t != m and t != "rposelib"}
        for m, p in MODULES.items()
    }
    # a package's __init__ that hands on its submodules is not a circle with them
    for m in graph:
        graph[m] = {
            t for t in graph[m] if not (m.startswith(t + ".") and MODULES[t].stem == "__init__")
        }
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for t in sorted(graph[m]):
            if state.get(t) == 1:
                raise AssertionError("import circle: " + " -> ".join(stack[stack.index(t) :] + [t]))
            if t not in state:
                visit(t)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)


def _allowed(module: str, target: str) -> bool:
    return any(
        module == m and (target == t or target.startswith(t + ".")) for m, t in INFERENCE_EXCEPTIONS
    )


def _reached(module: str) -> dict[str, str]:
    """Every rposelib module that importing ``module`` can load -> the module that imports it."""
    seen: dict[str, str] = {}
    todo = [module]
    while todo:
        m = todo.pop()
        for target, _, _ in _imports(MODULES[m]):
            if target in MODULES and target not in seen and not _allowed(m, target):
                seen[target] = m
                todo.append(target)
    return seen


@pytest.mark.parametrize("module", INFERENCE)
def test_inference_never_imports_the_generator_or_training(module: str) -> None:
    for target, node, _ in _imports(MODULES[module]):
        if _allowed(module, target):
            continue
        assert not target.startswith(NOT_FOR_INFERENCE), (
            f"inference module {module} imports {target} (line {node.lineno})"
        )


@pytest.mark.parametrize("module", INFERENCE)
def test_inference_never_reaches_the_metrics_or_training(module: str) -> None:
    reached = _reached(module)
    for target, via in sorted(reached.items()):
        assert not target.startswith(NOT_FOR_INFERENCE), (
            f"inference module {module} loads {target} (imported by {via})"
        )


def test_inference_exceptions_are_still_needed() -> None:
    for (module, target), why in INFERENCE_EXCEPTIONS.items():
        assert any(t.startswith(target) for t, _, _ in _imports(MODULES[module])), (
            f"{module} no longer imports {target} ({why}): drop its INFERENCE_EXCEPTIONS entry"
        )


@pytest.mark.parametrize("module", sorted(MODULES), ids=str)
def test_imports_inside_functions_say_why(module: str) -> None:
    path = MODULES[module]
    lines = path.read_text().splitlines()
    tree = ast.parse(path.read_text())
    top = _module_level(tree)
    for node in ast.walk(tree):
        if not isinstance(node, ast.Import | ast.ImportFrom) or id(node) in top:
            continue
        around = lines[node.lineno - 2 : node.end_lineno]
        assert any("#" in line for line in around), (
            f"{path.name}:{node.lineno} imports inside a function without a comment saying "
            "why; move it to the top of the module"
        )
