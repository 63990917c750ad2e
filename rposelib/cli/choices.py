"""The names the ``rpose`` parsers offer (presets, settings, variants, ...), without torch.

A parser lists its choices in ``--help`` and checks them on a usage error, so it
needs the names before any work starts; their homes import torch or the
synthetic world. A name whose home is light is imported from it; the others are
written here once, beside the home they mirror, and
``tests/test_cli_startup.py`` checks each against that home.
"""

from __future__ import annotations

from rposelib.pose3d.prior import SHIPPED_PRIORS

__all__ = [
    "CNN_BACKENDS",
    "PIPELINE_SETTINGS",
    "PIPELINE_VARIANTS",
    "RUN_OUTPUTS",
    "SEQUENCE_PRESETS",
    "SYNTH_PRESETS",
    "TINY_DATASETS",
]

#: :data:`rposelib.pipeline.PIPELINE_SETTINGS` (computed the same way, from the light prior module).
PIPELINE_SETTINGS: tuple[str, ...] = tuple(SHIPPED_PRIORS)
#: :data:`rposelib.pipeline.PIPELINE_VARIANTS`.
PIPELINE_VARIANTS: tuple[str, ...] = ("rpose", "rpose_conf", "rpose_noprior", "creg", "lifted")
#: :data:`rposelib.pose2d.backends.BACKENDS`.
CNN_BACKENDS: tuple[str, ...] = ("eager", "channels_last", "traced", "onnx")
#: :data:`rposelib.runner.OUTPUTS`.
RUN_OUTPUTS: tuple[str, ...] = ("jsonl", "csv", "video", "html")
#: ``sorted(rposelib.synth.scene.PRESETS)``.
SYNTH_PRESETS: tuple[str, ...] = ("itop", "itop_v2", "panoptic", "panoptic_v2")
#: :data:`rposelib.synth.sequence.SEQUENCE_PRESETS`.
SEQUENCE_PRESETS: tuple[str, ...] = ("itop", "panoptic")
#: :data:`rposelib.datasets.shards.TINY_DATASETS`.
TINY_DATASETS: tuple[str, ...] = ("itop_train", "itop_test", "panoptic_train", "panoptic_test")
