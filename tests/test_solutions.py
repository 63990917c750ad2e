"""The exercises' solutions (``notebooks/solutions/NN_name.py``) run and assert what the
notebooks tell the student to expect.

Each notebook ``notebooks/NN_name.ipynb`` has a solutions module of the same stem
holding ``exercise_1()``, ``exercise_2()``, ... (at least three); each function runs
one exercise (small under the smoke switch, which the test command sets) and asserts
its expected outcome. The notebook poses them under headings "### Exercise k: ...".
"""

from __future__ import annotations

import importlib.util
import json
import re
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
SOLUTIONS = ROOT / "notebooks" / "solutions"
MIN_EXERCISES = 3


def _module(path: Path) -> ModuleType:
    spec = importlib.util.spec_from_file_location(f"solutions_{path.stem}", path)
    assert spec is not None and spec.loader is not None, path
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _exercises(path: Path) -> list[str]:
    names = re.findall(r"^def (exercise_\d+)\(", path.read_text(), flags=re.M)
    return sorted(names, key=lambda n: int(n.split("_")[1]))


def _cases() -> list[tuple[Path, str]]:
    return [(p, n) for p in sorted(SOLUTIONS.glob("[0-9][0-9]_*.py")) for n in _exercises(p)]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_every_notebook_has_exercises_with_solutions(path: Path) -> None:
    sol = SOLUTIONS / f"{path.stem}.py"
    assert sol.exists(), f"{path.name} has no solutions module {sol.relative_to(ROOT)}"
    names = _exercises(sol)
    assert len(names) >= MIN_EXERCISES, f"{sol.name} holds {len(names)} exercises"
    assert names == [f"exercise_{k}" for k in range(1, len(names) + 1)], names
    nb = json.loads(path.read_text())
    text = "\n".join("".join(c["source"]) for c in nb["cells"] if c["cell_type"] == "markdown")
    for k in range(1, len(names) + 1):  # each exercise under its own heading
        assert re.search(rf"^#{{2,4}} Exercise {k}\b", text, flags=re.M), (
            f"{path.name} has no '### Exercise {k}' heading"
        )
    assert sol.name in text, f"{path.name} does not say where its solutions are ({sol.name})"


@pytest.mark.parametrize(
    ("path", "name"), _cases(), ids=lambda c: c.stem if isinstance(c, Path) else c
)
def test_solution_runs_and_meets_its_expectation(path: Path, name: str) -> None:
    getattr(_module(path), name)()
