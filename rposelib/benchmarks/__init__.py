"""Speed and accuracy benchmarks that print tables (``rpose bench``).

Each module here exposes ``run(quick: bool = False) -> str`` (its table as
Markdown text) and helpers that the study and the notebooks reuse (for example
:func:`rposelib.experiments.costs.cost_per_people`). They live inside the
package, not in a folder beside it, so that ``rpose bench`` works from an
installed wheel as from a checkout, and the study imports them like any other
module instead of loading files by path.
"""

from __future__ import annotations

from types import ModuleType

from rposelib.benchmarks import (
    finetune_real,
    grouping,
    lifting,
    lifting_guard,
    people,
    pipeline,
    pose2d,
    real2d,
    real3d,
    real_limbs,
    realism,
    regressor,
    scaling,
    synth,
    tracking,
)
from rposelib.config import set_environment_defaults
from rposelib.errors import ConfigError

#: Benchmark name -> module, in the order ``rpose bench`` runs them.
BENCHMARKS: dict[str, ModuleType] = {
    "finetune_real": finetune_real,
    "grouping": grouping,
    "lifting": lifting,
    "lifting_guard": lifting_guard,
    "people": people,
    "pipeline": pipeline,
    "pose2d": pose2d,
    "real2d": real2d,
    "real3d": real3d,
    "real_limbs": real_limbs,
    "realism": realism,
    "regressor": regressor,
    "scaling": scaling,
    "synth": synth,
    "tracking": tracking,
}

__all__ = ["BENCHMARKS", "load_benchmark", "run_benchmark"]


def load_benchmark(name: str) -> ModuleType:
    """The benchmark module called ``name`` (one of :data:`BENCHMARKS`)."""
    if name not in BENCHMARKS:
        raise ConfigError(f"unknown benchmark {name!r}; expected one of {sorted(BENCHMARKS)}")
    return BENCHMARKS[name]


def run_benchmark(name: str, quick: bool = False) -> str:
    """Run one benchmark's ``run(quick)`` and return its table as text.

    The run starts here, so the environment defaults are set here
    (:func:`rposelib.config.set_environment_defaults`), not when a benchmark is imported.
    """
    set_environment_defaults()
    return str(load_benchmark(name).run(quick=quick))
