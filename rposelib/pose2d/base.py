"""The contract every 2D pose CNN (MPM, RPM, HG) shares: :class:`PoseCNN` and its helpers.

The three architectures of the paper's Table 1 (listed in
:mod:`rposelib.pose2d.models`, which builds them by name) live in their own
modules and share the :class:`PoseCNN` interface defined here.

Contract of every model
-----------------------
Input ``x``: ``(B, 1, H, W)`` float tensor, depth normalised with
:func:`normalize_depth` (``[0, 8] m -> [-0.5, 0.5]``), any ``H, W >= 1``.

``model(x)`` returns a list with one ``(heatmaps, pafs)`` pair per stage
(stage 1 first, the final prediction last), for intermediate supervision:

- ``heatmaps``: ``(B, J + 1, h, w)``; channel ``j < J`` is the confidence map
  of joint ``skeleton.JOINT_NAMES[j]``, channel ``J`` (the last) is the
  background map (OpenPose's convention, also the one of idiap/residual_pose).
- ``pafs``: ``(B, 2 L, h, w)``; channels ``(2 l, 2 l + 1)`` are the ``(x, y)``
  (i.e. ``(u, v)``) components of the field of limb ``skeleton.LIMBS[l]``.

The outputs are linear (no sigmoid / tanh); what they mean is fixed by the
targets they are trained on (:mod:`rposelib.pose2d.targets`); the channel
layout above is the one the targets and the grouping must agree on.

Padding and the output grid
---------------------------
Every architecture needs its input to be a multiple of some size
(:attr:`PoseCNN.input_multiple`: 8 for MPM/RPM, 64 for HG whose hourglass
pools four times below stride 4). ``forward`` pads the input on the **right
and bottom only** with :data:`PAD_VALUE` (= ``normalize_depth(0)`` = -0.5,
i.e. "no reading", the sensor's own value for empty pixels), runs the
network, and crops the outputs back to ``h = ceil(H / s)``, ``w = ceil(W / s)``
with ``s = model.stride`` (see :func:`output_grid_shape`). Because padding is
only added after the last row/column, output cell ``(i, j)`` always covers
input pixels ``[s*i, s*i + s - 1] x [s*j, s*j + s - 1]`` regardless of the
input size.

Pixel-centre convention: integer pixel coordinates are pixel *centres*
(pixel ``(u, v)`` spans ``[u - 0.5, u + 0.5]``, OpenCV's convention). Output
cell ``i`` is the block of ``s`` input pixels ``s*i .. s*i + s - 1``, so its
centre is at input coordinate ``s*i + (s - 1) / 2``:
:func:`heatmap_to_image_coords` ``(uv) = uv * s + (s - 1) / 2`` and
:func:`image_to_heatmap_coords` is its inverse. Targets must be rendered with
the same mapping (a joint at input pixel ``u`` peaks at output coordinate
``(u - (s - 1) / 2) / s``) so that decoding a peak and mapping it back lands on
the joint.
"""

from __future__ import annotations

from typing import Any, Final, TypeVar

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from rposelib.errors import ConfigError, ShapeError, ValueRangeError, describe_array
from rposelib.skeleton import NUM_JOINTS, NUM_LIMBS

__all__ = [
    "MAX_DEPTH_M",
    "PAD_VALUE",
    "DEFAULT_INPUT_SCALE",
    "PoseCNN",
    "check_positive_int",
    "StageOutputs",
    "denormalize_depth",
    "heatmap_to_image_coords",
    "image_to_heatmap_coords",
    "normalize_depth",
    "output_grid_shape",
    "predict_maps",
]

#: Depth (metres) mapped to +0.5; farther readings are clipped to it.
MAX_DEPTH_M: Final[float] = 8.0
#: Normalised value of "no reading" (depth 0 m); also the value used for padding.
PAD_VALUE: Final[float] = -0.5
#: Resize factor of the full depth frame before the CNN, for a new model (training
#: and a :class:`~rposelib.pose2d.detector.Detector` built without a checkpoint). A
#: checkpoint records the factor its model was trained at, and a detector loaded
#: from it uses that one (the shipped MPM's is in ``data/README.md``).
DEFAULT_INPUT_SCALE: Final[float] = 0.5

#: One ``(heatmaps (B, J+1, h, w), pafs (B, 2L, h, w))`` pair per stage.
StageOutputs = list[tuple[torch.Tensor, torch.Tensor]]

ArrayT = TypeVar("ArrayT", np.ndarray, torch.Tensor)


# --------------------------------------------------------------------------- depth


def normalize_depth(depth_m: ArrayT) -> ArrayT:
    """Map depth in metres linearly from ``[0, 8]`` m to ``[-0.5, 0.5]`` (the paper's input).

    ``0`` (no reading) maps to ``-0.5``; readings above 8 m are clipped to
    ``+0.5`` (nothing the sensors of interest report beyond that is useful);
    negative readings, which the library never produces (loaders turn them into
    0), are treated as "no reading" and also map to ``-0.5``.

    Args:
        depth_m: depth of any shape, metres, ``numpy.ndarray`` or ``torch.Tensor``
            (e.g. ``(H, W)``, ``(B, H, W)`` or ``(B, 1, H, W)``).

    Returns:
        Same shape and container type. numpy input gives ``float32``; a floating
        tensor keeps its dtype and device, an integer tensor becomes ``float32``.

    Raises:
        ValueRangeError: if the input contains NaN or infinite values (sanitize
            the frame with :func:`rposelib.frames.sanitize_depth` first).
        ShapeError: if the input is neither a numpy array nor a tensor.
    """
    if isinstance(depth_m, torch.Tensor):
        d = depth_m if depth_m.is_floating_point() else depth_m.to(torch.float32)
        if not bool(torch.isfinite(d).all()):
            bad = int((~torch.isfinite(d)).sum())
            raise ValueRangeError(
                f"normalize_depth: {bad} non-finite value(s) in depth {describe_array(d)}; "
                "expected finite metres with 0 = no reading (use frames.sanitize_depth)"
            )
        return d.clamp(0.0, MAX_DEPTH_M) * (1.0 / MAX_DEPTH_M) - 0.5
    if isinstance(depth_m, np.ndarray | np.generic | list | tuple | float | int):
        d = np.asarray(depth_m, dtype=np.float32)
        finite = np.isfinite(d)
        if not finite.all():
            raise ValueRangeError(
                f"normalize_depth: {int((~finite).sum())} non-finite value(s) in depth "
                f"{describe_array(d)}; expected finite metres with 0 = no reading "
                "(use frames.sanitize_depth)"
            )
        out = np.clip(d, 0.0, MAX_DEPTH_M) * np.float32(1.0 / MAX_DEPTH_M) - np.float32(0.5)
        return out.astype(np.float32, copy=False)
    raise ShapeError(
        f"normalize_depth: expected a numpy array or torch tensor of depth in metres, "
        f"got {describe_array(depth_m)}"
    )


def denormalize_depth(x: ArrayT) -> ArrayT:
    """Inverse of :func:`normalize_depth` on its range: ``(x + 0.5) * 8`` metres.

    Values that :func:`normalize_depth` clipped are not recovered (a reading
    of 10 m comes back as 8 m, a 0 stays 0).

    Args:
        x: normalised depth, any shape, numpy array or tensor.

    Returns:
        Depth in metres, same shape and container type.
    """
    if isinstance(x, torch.Tensor):
        return (x + 0.5) * MAX_DEPTH_M
    return ((np.asarray(x, dtype=np.float32) + np.float32(0.5)) * np.float32(MAX_DEPTH_M)).astype(
        np.float32, copy=False
    )


# --------------------------------------------------------------------------- coordinates


def output_grid_shape(height: int, width: int, stride: int) -> tuple[int, int]:
    """Output grid size ``(ceil(H / s), ceil(W / s))`` of a model of stride ``s``.

    Args:
        height: input height H, pixels (>= 1).
        width: input width W, pixels (>= 1).
        stride: the model's output stride (``model.stride``).

    Returns:
        ``(h, w)`` of every stage's heatmaps and PAFs.

    Raises:
        ValueRangeError: for a non-positive size or stride.
    """
    if int(height) < 1 or int(width) < 1 or int(stride) < 1:
        raise ValueRangeError(
            f"output_grid_shape: need height, width, stride >= 1, got {height}, {width}, {stride}"
        )
    s = int(stride)
    return (int(height) + s - 1) // s, (int(width) + s - 1) // s


def _check_uv(uv: Any, name: str) -> None:
    shape = getattr(uv, "shape", None)
    if shape is None or len(shape) == 0 or shape[-1] not in (2, 3):
        raise ShapeError(
            f"{name}: expected an array (..., 2) of (u, v) or (..., 3) of (u, v, score), "
            f"got {describe_array(uv)}"
        )


def _affine_uv(uv: ArrayT, scale: float, offset: float, name: str) -> ArrayT:
    if isinstance(uv, torch.Tensor):
        _check_uv(uv, name)
        out = uv.to(torch.float32) if not uv.is_floating_point() else uv.clone()
        out[..., :2] = out[..., :2] * scale + offset
        return out
    arr = np.asarray(uv)
    _check_uv(arr, name)
    out = arr.astype(np.float32 if arr.dtype != np.float64 else np.float64, copy=True)
    out[..., :2] = out[..., :2] * scale + offset
    return out


def heatmap_to_image_coords(uv_out: ArrayT, stride: int) -> ArrayT:
    """Map output-grid coordinates to full-frame input pixels: ``u_in = s * u_out + (s - 1) / 2``.

    Pixel-centre convention (see the module docstring): integer coordinates
    are pixel centres on both grids; output cell ``i`` covers input pixels
    ``s*i .. s*i + s - 1``, whose centre is ``s*i + (s - 1) / 2``. Sub-cell
    (fractional) peak positions map linearly. This holds for any input size
    because models only pad after the last row/column.

    Args:
        uv_out: ``(..., 2)`` ``(u, v)`` = (column, row) on the output grid, or
            ``(..., 3)`` ``(u, v, score)`` whose score column is passed through.
            numpy array or tensor.
        stride: the model's output stride (``model.stride``).

    Returns:
        Same shape, ``(u, v)`` in input pixels (a new array; float32, or float64
        for float64 numpy input; tensors keep a floating dtype).

    Raises:
        ShapeError: if the last axis is not 2 or 3.
        ValueRangeError: if ``stride < 1``.
    """
    if int(stride) < 1:
        raise ValueRangeError(f"heatmap_to_image_coords: stride must be >= 1, got {stride}")
    s = float(stride)
    return _affine_uv(uv_out, s, (s - 1.0) / 2.0, "heatmap_to_image_coords")


def image_to_heatmap_coords(uv_in: ArrayT, stride: int) -> ArrayT:
    """Inverse of :func:`heatmap_to_image_coords`: ``u_out = (u_in - (s - 1) / 2) / s``.

    Use it to place target Gaussians / PAF segments on the output grid.

    Args:
        uv_in: ``(..., 2)`` or ``(..., 3)`` (score passed through), input pixels.
        stride: the model's output stride.

    Returns:
        Same shape, coordinates on the output grid.
    """
    if int(stride) < 1:
        raise ValueRangeError(f"image_to_heatmap_coords: stride must be >= 1, got {stride}")
    s = float(stride)
    return _affine_uv(uv_in, 1.0 / s, -(s - 1.0) / (2.0 * s), "image_to_heatmap_coords")


# --------------------------------------------------------------------------- base class


class PoseCNN(nn.Module):
    """Base class of the bottom-up 2D pose CNNs (confidence maps + PAFs, multi-stage).

    Subclasses set :attr:`arch`, :attr:`stride`, :attr:`input_multiple`, build
    their layers, store their architecture options in ``self._config`` and
    implement :meth:`forward_padded`.

    Attributes:
        arch: ``"mpm"``, ``"rpm"`` or ``"hg"``.
        stride: output stride s (input pixels per output cell).
        input_multiple: the padded input size must be a multiple of this.
        num_joints: J (heatmaps have J + 1 channels, the last is background).
        num_limbs: L (PAFs have 2 L channels).
        num_stages: number of ``(heatmaps, pafs)`` pairs ``forward`` returns.
    """

    arch: str = ""
    stride: int = 1
    input_multiple: int = 1

    def __init__(self, num_joints: int = NUM_JOINTS, num_limbs: int = NUM_LIMBS) -> None:
        super().__init__()
        if int(num_joints) < 1 or int(num_limbs) < 1:
            raise ConfigError(
                f"{type(self).__name__}: num_joints and num_limbs must be >= 1, "
                f"got {num_joints}, {num_limbs}"
            )
        self.num_joints = int(num_joints)
        self.num_limbs = int(num_limbs)
        self.num_stages = 0
        self._config: dict[str, Any] = {}

    @property
    def heatmap_channels(self) -> int:
        """J + 1 (joints plus background)."""
        return self.num_joints + 1

    @property
    def paf_channels(self) -> int:
        """2 L (x and y per limb)."""
        return 2 * self.num_limbs

    def config(self) -> dict[str, Any]:
        """Plain-python config that rebuilds this model with :func:`build_model`."""
        return {
            "arch": self.arch,
            "num_joints": self.num_joints,
            "num_limbs": self.num_limbs,
            **self._config,
        }

    def output_shape(self, height: int, width: int) -> tuple[int, int]:
        """``(h, w)`` of the outputs for an ``(H, W)`` input (``ceil(H/s), ceil(W/s)``)."""
        return output_grid_shape(height, width, self.stride)

    def forward_padded(self, x: torch.Tensor) -> StageOutputs:
        """Run the network on an input whose H, W are multiples of :attr:`input_multiple`."""
        raise NotImplementedError

    def forward(self, x: torch.Tensor) -> StageOutputs:
        """Predict confidence maps and PAFs at every stage.

        Args:
            x: ``(B, 1, H, W)`` float, normalised depth (:func:`normalize_depth`),
                any ``H, W >= 1``.

        Returns:
            ``[(heatmaps (B, J+1, h, w), pafs (B, 2L, h, w)), ...]``, one pair per
            stage, the final prediction last; ``(h, w) = output_shape(H, W)``.

        Raises:
            ShapeError: if ``x`` is not a 4-D floating tensor with one channel.
        """
        if not isinstance(x, torch.Tensor) or x.ndim != 4 or x.shape[1] != 1:
            raise ShapeError(
                f"{type(self).__name__}.forward: expected normalised depth (B, 1, H, W), "
                f"got {describe_array(x)}"
            )
        if not x.is_floating_point():
            raise ShapeError(
                f"{type(self).__name__}.forward: expected a floating tensor, "
                f"got {describe_array(x)}"
            )
        b, _, h_in, w_in = x.shape
        if b < 1 or h_in < 1 or w_in < 1:
            raise ShapeError(f"{type(self).__name__}.forward: empty input {describe_array(x)}")
        m = self.input_multiple
        pad_h = (-h_in) % m
        pad_w = (-w_in) % m
        if pad_h or pad_w:
            x = F.pad(x, (0, pad_w, 0, pad_h), mode="constant", value=PAD_VALUE)
        outs = self.forward_padded(x)
        h, w = self.output_shape(h_in, w_in)
        if outs[0][0].shape[-2:] != (h, w):
            outs = [(hm[..., :h, :w], pf[..., :h, :w]) for hm, pf in outs]
        return outs


# --------------------------------------------------------------------------- factory


@torch.no_grad()
def predict_maps(
    model: PoseCNN,
    depth_m: np.ndarray | torch.Tensor,
    batch_size: int = 8,
    stage: int = -1,
) -> tuple[np.ndarray, np.ndarray]:
    """Run a model on depth frames in metres and return one stage's maps as numpy.

    Normalises with :func:`normalize_depth`, runs in eval mode without
    gradients (the model's train/eval mode is restored afterwards) on the
    model's device, in chunks of ``batch_size`` frames.

    Args:
        model: a :class:`PoseCNN`.
        depth_m: ``(H, W)`` or ``(B, H, W)`` float depth, metres, 0 = no reading.
        batch_size: frames per forward pass.
        stage: which stage's output (default the last, the final prediction).

    Returns:
        ``(heatmaps, pafs)`` float32: ``(J+1, h, w)`` and ``(2L, h, w)`` for a
        single frame, ``(B, J+1, h, w)`` and ``(B, 2L, h, w)`` for a batch, on the
        output grid (map coordinates back with :func:`heatmap_to_image_coords`).

    Raises:
        ShapeError: if ``depth_m`` is not 2-D or 3-D.
        ValueRangeError: for non-finite depth, or a stage index out of range.
    """
    single = getattr(depth_m, "ndim", None) == 2
    if getattr(depth_m, "ndim", None) not in (2, 3):
        raise ShapeError(
            "predict_maps: expected depth (H, W) or (B, H, W) in metres, "
            f"got {describe_array(depth_m)}"
        )
    if not -model.num_stages <= stage < model.num_stages:
        raise ValueRangeError(
            f"predict_maps: stage {stage} out of range for a {model.num_stages}-stage model"
        )
    x = normalize_depth(
        depth_m if isinstance(depth_m, torch.Tensor) else torch.from_numpy(np.asarray(depth_m))
    ).to(torch.float32)
    x = x.reshape(-1, 1, x.shape[-2], x.shape[-1])
    device = next(model.parameters()).device
    was_training = model.training
    model.eval()
    try:
        hms, pafs = [], []
        for i in range(0, x.shape[0], max(int(batch_size), 1)):
            hm, paf = model(x[i : i + batch_size].to(device))[stage]
            hms.append(hm.float().cpu().numpy())
            pafs.append(paf.float().cpu().numpy())
    finally:
        model.train(was_training)
    hm_all, paf_all = np.concatenate(hms), np.concatenate(pafs)
    if single:
        return hm_all[0], paf_all[0]
    return hm_all, paf_all


def check_positive_int(owner: str, **values: Any) -> None:
    """Raise ConfigError unless every value is an int >= 1 (helper for the subclasses)."""
    for key, value in values.items():
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or int(value) < 1:
            raise ConfigError(f"{owner}: option {key} must be an integer >= 1, got {value!r}")
