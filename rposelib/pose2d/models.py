"""The 2D pose CNNs by name: :func:`build_model`, :func:`model_config`, :func:`count_parameters`.

Three architectures from the paper's Table 1, each in its own module, all
sharing the :class:`~rposelib.pose2d.base.PoseCNN` interface of
:mod:`rposelib.pose2d.base` (input and output contract, padding, depth
normalisation, heatmap coordinates):

- ``"mpm"`` -- MobileNet pose machine, 4 stages, output stride 8
  (:mod:`rposelib.pose2d.mpm`);
- ``"rpm"`` -- residual pose machine, 2 stages, output stride 8
  (:mod:`rposelib.pose2d.rpm`);
- ``"hg"`` -- 2-stack hourglass with a duplicated PAF head, output stride 4
  (:mod:`rposelib.pose2d.hourglass`).

The contract's names (:func:`normalize_depth`, :class:`PoseCNN`, ...) are also
importable from here, the one module a user of the CNNs needs.
"""

from __future__ import annotations

from typing import Any, Final

import numpy as np
import torch
from torch import nn

from rposelib.errors import ConfigError
from rposelib.pose2d.base import (
    MAX_DEPTH_M,
    PAD_VALUE,
    PoseCNN,
    StageOutputs,
    denormalize_depth,
    heatmap_to_image_coords,
    image_to_heatmap_coords,
    normalize_depth,
    output_grid_shape,
    predict_maps,
)
from rposelib.pose2d.hourglass import StackedHourglass
from rposelib.pose2d.mpm import MPM
from rposelib.pose2d.rpm import RPM
from rposelib.skeleton import NUM_JOINTS, NUM_LIMBS

__all__ = [
    "ARCHITECTURES",
    "OPTION_RANGES",
    "MAX_DEPTH_M",
    "PAD_VALUE",
    "PoseCNN",
    "StageOutputs",
    "build_model",
    "count_parameters",
    "denormalize_depth",
    "heatmap_to_image_coords",
    "image_to_heatmap_coords",
    "model_config",
    "normalize_depth",
    "output_grid_shape",
    "predict_maps",
]

#: arch name -> its class.
ARCHITECTURES: Final[dict[str, type[PoseCNN]]] = {
    "mpm": MPM,
    "rpm": RPM,
    "hg": StackedHourglass,
}


#: option -> (lowest, highest) integer value :func:`build_model` accepts: wide enough for
#: every published configuration, narrow enough that a damaged config cannot ask for
#: gigabytes of weights or activations.
OPTION_RANGES: Final[dict[str, tuple[int, int]]] = {
    "num_joints": (1, 100),
    "num_limbs": (1, 200),
    "num_stages": (1, 12),
    "num_stacks": (1, 8),
    "width": (1, 1024),
    "stem_channels": (1, 1024),
    "inter_channels": (1, 1024),
    "hg_channels": (1, 1024),
    "stage_depth": (1, 32),
    "depth": (1, 6),
    "blocks": (1, 16),
}


def build_model(
    arch: str,
    num_joints: int = NUM_JOINTS,
    num_limbs: int = NUM_LIMBS,
    seed: int | None = None,
    **config: Any,
) -> PoseCNN:
    """Build a 2D pose CNN by name.

    Args:
        arch: ``"mpm"``, ``"rpm"`` or ``"hg"`` (case-insensitive).
        num_joints: J, 15 for the ITOP skeleton.
        num_limbs: L, 14 for the ITOP skeleton.
        seed: if given, the weights are initialised from ``torch.manual_seed(seed)``
            inside a forked RNG (the global RNG is left untouched), so the same
            seed gives the same weights.
        **config: architecture options of the chosen class (see
            :class:`rposelib.pose2d.mpm.MPM`, :class:`rposelib.pose2d.rpm.RPM`,
            :class:`rposelib.pose2d.hourglass.StackedHourglass`), e.g.
            ``num_stages=2`` or ``width=32``. ``build_model(**model_config(m))``
            rebuilds ``m``'s architecture.

    Returns:
        The model, in training mode, on CPU.

    Raises:
        ConfigError: for an unknown architecture or option, or a bad value.
    """
    if not isinstance(arch, str) or arch.lower() not in ARCHITECTURES:
        raise ConfigError(
            f"build_model: unknown architecture {arch!r}; expected one of {sorted(ARCHITECTURES)}"
        )
    cls = ARCHITECTURES[arch.lower()]
    class_name = cls.__name__
    allowed = set(getattr(cls, "CONFIG_KEYS", ()))
    unknown = sorted(str(k) for k in set(config) - allowed)
    if unknown:
        raise ConfigError(
            f"build_model({arch!r}): unknown option(s) {unknown}; "
            f"{class_name} accepts {sorted(allowed)}"
        )
    sizes = {"num_joints": num_joints, "num_limbs": num_limbs, **config}
    for key, value in sizes.items():
        lo, hi = OPTION_RANGES.get(key, (1, 4096))
        if (
            isinstance(value, bool)
            or not isinstance(value, int | np.integer)
            or not lo <= value <= hi
        ):
            raise ConfigError(
                f"build_model({arch!r}): option {key} must be an integer in [{lo}, {hi}], "
                f"got {value!r}"
            )
    if seed is None:
        return cls(num_joints=num_joints, num_limbs=num_limbs, **config)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(int(seed))
        return cls(num_joints=num_joints, num_limbs=num_limbs, **config)


def count_parameters(model: nn.Module, trainable_only: bool = True) -> int:
    """Number of (trainable) parameters of a model (BatchNorm running stats excluded)."""
    return int(sum(p.numel() for p in model.parameters() if p.requires_grad or not trainable_only))


def model_config(model: nn.Module) -> dict[str, Any]:
    """Architecture config of a model built by :func:`build_model`.

    The dict holds only plain python values (str, int, float, bool), so it can
    go into a checkpoint; ``build_model(**model_config(model))`` rebuilds the
    same architecture (load the state dict into it).

    Raises:
        ConfigError: if ``model`` is not a :class:`PoseCNN`.
    """
    if not isinstance(model, PoseCNN):
        raise ConfigError(
            f"model_config: expected a PoseCNN built by build_model, got {type(model).__name__}"
        )
    return dict(model.config())
