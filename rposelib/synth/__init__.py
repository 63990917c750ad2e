"""Synthetic depth people: bodies, poses, scenes, sensor models and the renderer.

The default data source of every notebook::

    from rposelib.synth import generate
    frames = generate("itop", 100, seed=0)      # list[rposelib.frames.Frame]

Two worlds live here. The **first** (presets ``itop``, ``panoptic``) is what
the shipped models were trained on; the **realistic** one (presets
``itop_v2``, ``panoptic_v2``) has skinned, clothed bodies, device-true sensor
models, furnished rooms and per-dataset joint labels, and
:mod:`~rposelib.synth.realism` measures both against real sensor frames.

Realistic world: :mod:`~rposelib.synth.avatar` (rest-pose meshes of clothed
identities, linear blend skinning), :mod:`~rposelib.synth.devices` (Xtion,
Kinect v1 and Kinect v2 from their physics), :mod:`~rposelib.synth.rooms`
(camera placement, furniture, framings, background removal),
:mod:`~rposelib.synth.labels` (ITOP's and CMU Panoptic's joint definitions),
:mod:`~rposelib.synth.realism` (statistics that compare frames with real ones).

First world: :mod:`~rposelib.synth.body` (volumetric bodies and anthropometry),
:mod:`~rposelib.synth.poses` (joint angles, action families, forward
kinematics), :mod:`~rposelib.synth.scene` (the ``itop`` and ``panoptic``
presets), :mod:`~rposelib.synth.sensor` (structured-light and time-of-flight
noise models), :mod:`~rposelib.synth.render` (Open3D ray casting),
:mod:`~rposelib.synth.generate` (frames, visibility rule),
:mod:`~rposelib.synth.stats` (limb lengths, visibility, occlusion, surface
offsets of any frames); ``rpose generate`` is :mod:`rposelib.cli.generate` and
the pictures of frames are in :mod:`rposelib.viz.frame_plots`.
"""

from rposelib.synth.generate import (
    VISIBILITY_MARGIN,
    compute_visibility,
    generate,
    iter_frames,
    make_frame,
    make_frame_and_render,
)
from rposelib.synth.scene import PRESETS, get_preset

__all__ = [
    "generate",
    "iter_frames",
    "make_frame",
    "make_frame_and_render",
    "compute_visibility",
    "VISIBILITY_MARGIN",
    "PRESETS",
    "get_preset",
]
