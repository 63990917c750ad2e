"""Frames the viewer and overlay tests draw: stick people of the one builder the project keeps."""

from __future__ import annotations

from rposelib.camera import get_camera
from rposelib.frames import Frame
from rposelib.testing.layouts import simple_frames


def stick_frame(camera: str = "itop", n_people: int = 2, seed: int = 0) -> Frame:
    """One frame of :func:`rposelib.testing.layouts.simple_frames` at a camera preset."""
    return simple_frames(1, get_camera(camera), n_people, seed=seed)[0]
