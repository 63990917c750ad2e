"""A function defined in a notebook's code cell, compiled on its own for a test.

The notebooks write their ideas by hand ("from scratch, then the library"); the
tests check that hand-written code against the library on other inputs than the
notebook's, without a copy of it in the test that could drift from the notebook.
"""

from __future__ import annotations

import ast
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any


def notebook_function(notebook: Path, name: str, namespace: dict[str, Any]) -> Callable:
    """The function ``name`` as the one code cell of ``notebook`` that defines it writes it.

    Args:
        notebook: the ``.ipynb`` file.
        name: the function's name.
        namespace: the globals it needs (``np``, ``sk``, ...).
    """
    cells = json.loads(Path(notebook).read_text())["cells"]
    hits = [
        "".join(c["source"])
        for c in cells
        if c["cell_type"] == "code" and f"def {name}(" in "".join(c["source"])
    ]
    assert len(hits) == 1, f"{Path(notebook).name} must define {name} in one code cell"
    defs = [n for n in ast.parse(hits[0]).body if isinstance(n, ast.FunctionDef)]
    module = ast.Module(body=[n for n in defs if n.name == name], type_ignores=[])
    namespace = dict(namespace)
    exec(compile(module, str(notebook), "exec"), namespace)
    return namespace[name]
