"""Residual and coordinate pose regressors (Section III of the paper).

The regressor refines a rough *lifted* pose ``x̄`` (the 2D landmarks
back-projected with their depth, on the body surface) into the anatomical pose
``x*``. The residual variants learn only the correction::

    x̂ = f(x̄) + x̄            (R-Pose, R-Pose*, R-Pose⁻)
    x̂ = f(x̄)                 (C-Reg: the same MLP regresses coordinates)

Architecture (:class:`PoseRegressor`)::

    input (J·C) ──Linear──▶ width ──[Block]×S──▶ Linear ──▶ J·3  (+ shortcut)
    Block(h) = h + Dropout(ReLU(BatchNorm(Linear_{width→width}(h))))

One fully-connected layer per block. With width 2048, S = 3 and J = 15 this
gives 12,787,757 trainable parameters, the paper's "about 12.7 M" (two FC
layers per block, as in Martinez et al.'s baseline, would give 25.4 M; a block
of one layer is the structure that matches the reported size).

Variants (:data:`VARIANTS`):

- ``rpose``: J×3 lifted pose with the limb prior filling missed joints.
- ``rpose_conf`` (R-Pose*): J×4 input, the 4th column the 2D detection score
  (0.1 for joints recovered by the prior); the shortcut drops the 4th column.
- ``rpose_noprior`` (R-Pose⁻): the same network as ``rpose``, trained and
  evaluated on poses lifted without the prior (missed joints at a dummy value).
- ``creg`` (C-Reg): no global shortcut.

Standardisation and the shortcut
--------------------------------
Inputs and targets are standardised per coordinate (J·3 means and standard
deviations) with training statistics. For the residual variants input and
target share *the same* statistics (computed from the training targets, the
true poses), so standardisation is one affine map ``s(x) = (x - μ) / σ`` and::

    s(x̂) = f(s(x̄)) + s(x̄)   ⇔   x̂ = x̄ + σ ⊙ f(s(x̄))

i.e. the network predicts the residual ``x* - x̄`` divided by ``σ`` and the
shortcut is an exact identity in metres as well (a network whose last layer is
zero returns its input unchanged). C-Reg uses separate input and target
statistics (as a plain coordinate regressor would). The confidence column of
R-Pose* is passed through unstandardised (it already lies in [0, 1]).
The statistics live in the model's buffers and in the checkpoint's ``stats``.
"""

from __future__ import annotations

import copy
import math
import numbers
import os
import warnings
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from rposelib.checkpoints import dequantize_rows, load_checkpoint, quantize_rows, save_checkpoint
from rposelib.config import DATA_DIR
from rposelib.errors import CheckpointError, ConfigError, ShapeError, describe_array
from rposelib.skeleton import NUM_JOINTS

__all__ = [
    "VARIANTS",
    "VARIANT_LABELS",
    "RegressorConfig",
    "CONFIG_RANGES",
    "PoseRegressor",
    "Standardizer",
    "fit_standardizer",
    "build_regressor",
    "count_parameters",
    "fuse_batchnorm",
    "FastRegressor",
    "fast_regressor",
    "save_regressor",
    "load_regressor",
    "quantize_rows",
    "dequantize_rows",
    "load_variants",
    "SHIPPED_DIR",
    "parameter_summary",
]

#: Variant name -> (input channels per joint, global shortcut, lifting mode).
VARIANTS: dict[str, dict[str, Any]] = {
    "rpose": {"channels": 3, "residual": True, "lifting": "prior"},
    "rpose_conf": {"channels": 4, "residual": True, "lifting": "prior"},
    "rpose_noprior": {"channels": 3, "residual": True, "lifting": "dummy"},
    "creg": {"channels": 3, "residual": False, "lifting": "prior"},
}
#: Labels as the paper's Table 2 writes them.
VARIANT_LABELS: dict[str, str] = {
    "lifted": "Lifted only",
    "rpose": "R-Pose",
    "rpose_conf": "R-Pose*",
    "rpose_noprior": "R-Pose⁻",
    "creg": "C-Reg",
}


#: Integer fields of :class:`RegressorConfig` -> (lowest, highest): a width of 4096 with
#: 8 blocks is 134 M weights (0.5 GB); a damaged config (``width: 10**7``) is refused
#: before anything is allocated.
CONFIG_RANGES: dict[str, tuple[int, int]] = {
    "width": (1, 4096),
    "num_blocks": (0, 8),
    "num_joints": (1, 100),
}


@dataclass
class RegressorConfig:
    """Everything that rebuilds a regressor (stored in the checkpoint).

    Attributes:
        variant: one of :data:`VARIANTS`.
        width: features of the hidden layers (paper: 2048).
        num_blocks: residual blocks S (paper: 3).
        dropout: dropout probability inside each block.
        num_joints: J (15).
        zero_init: initialise the last layer to zero (the network starts as the identity
            for the residual variants; the paper does not say how it initialises).
    """

    variant: str = "rpose"
    width: int = 2048
    num_blocks: int = 3
    dropout: float = 0.25
    num_joints: int = NUM_JOINTS
    zero_init: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.variant, str) or self.variant not in VARIANTS:
            raise ConfigError(
                f"unknown regressor variant {self.variant!r}; expected one of {list(VARIANTS)}"
            )
        for name, (lo, hi) in CONFIG_RANGES.items():
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or not lo <= v <= hi:
                raise ConfigError(f"{name} must be an integer in [{lo}, {hi}], got {v!r}")
        d = self.dropout
        if (
            isinstance(d, bool)
            or not isinstance(d, numbers.Real)
            or not math.isfinite(float(d))
            or not 0.0 <= float(d) < 1.0
        ):
            raise ConfigError(f"dropout must be a number in [0, 1), got {d!r}")
        if not isinstance(self.zero_init, bool):
            raise ConfigError(f"zero_init must be True or False, got {self.zero_init!r}")

    @property
    def channels(self) -> int:
        """Input values per joint: 3 (x, y, z) or 4 (x, y, z, confidence)."""
        return int(VARIANTS[self.variant]["channels"])

    @property
    def residual(self) -> bool:
        """Whether the global shortcut x̂ = f(x̄) + x̄ is used."""
        return bool(VARIANTS[self.variant]["residual"])

    @property
    def lifting(self) -> str:
        """Lifting mode of the poses this variant sees: ``"prior"`` or ``"dummy"``."""
        return str(VARIANTS[self.variant]["lifting"])

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class Standardizer:
    """Per-coordinate standardisation ``(x - mean) / std``.

    Attributes:
        in_mean, in_std: (J, 3) float32 metres, statistics of the input coordinates.
        out_mean, out_std: (J, 3) float32 metres, statistics of the targets (equal to the
            input ones for residual variants, see the module docstring).
    """

    in_mean: np.ndarray
    in_std: np.ndarray
    out_mean: np.ndarray
    out_std: np.ndarray
    shared: bool = field(default=True)

    def to_dict(self) -> dict[str, Any]:
        return {
            "in_mean": torch.as_tensor(self.in_mean, dtype=torch.float32),
            "in_std": torch.as_tensor(self.in_std, dtype=torch.float32),
            "out_mean": torch.as_tensor(self.out_mean, dtype=torch.float32),
            "out_std": torch.as_tensor(self.out_std, dtype=torch.float32),
            "shared": bool(self.shared),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Standardizer:
        keys = ("in_mean", "in_std", "out_mean", "out_std")
        missing = [k for k in keys if k not in d]
        if missing:
            raise CheckpointError(f"regressor stats lack keys {missing}; expected {keys}")
        arrs = {k: np.asarray(torch.as_tensor(d[k]).numpy(), dtype=np.float32) for k in keys}
        return cls(**arrs, shared=bool(d.get("shared", True)))

    def standardize_input(self, x: np.ndarray) -> np.ndarray:
        """(N, J, 3) metres -> (N, J, 3) standardised."""
        return (x - self.in_mean) / self.in_std

    def standardize_target(self, y: np.ndarray) -> np.ndarray:
        """(N, J, 3) metres -> (N, J, 3) standardised."""
        return (y - self.out_mean) / self.out_std

    def destandardize_target(self, z: np.ndarray) -> np.ndarray:
        """(N, J, 3) standardised -> (N, J, 3) metres."""
        return z * self.out_std + self.out_mean


def fit_standardizer(
    inputs: np.ndarray,
    targets: np.ndarray,
    valid: np.ndarray | None = None,
    shared: bool = True,
    min_std: float = 1e-3,
) -> Standardizer:
    """Training statistics per coordinate.

    Args:
        inputs: (N, J, 3) float metres, lifted poses.
        targets: (N, J, 3) float metres, true poses.
        valid: (N, J) bool, which target joints are labelled (others are ignored).
        shared: use the targets' statistics for the inputs as well (residual variants).
        min_std: floor of the standard deviation, metres.

    Returns:
        The :class:`Standardizer`.
    """
    inputs = np.asarray(inputs, dtype=np.float64)
    targets = np.asarray(targets, dtype=np.float64)
    if inputs.ndim != 3 or inputs.shape[2] != 3 or targets.shape != inputs.shape:
        raise ShapeError(
            f"inputs {describe_array(inputs)} and targets {describe_array(targets)} must both "
            "be (N, J, 3) metres"
        )
    if valid is None:
        valid = np.ones(inputs.shape[:2], dtype=bool)
    w = np.asarray(valid, dtype=np.float64)[..., None]
    n = np.maximum(w.sum(0), 1.0)
    t_mean = (targets * w).sum(0) / n
    t_std = np.sqrt((((targets - t_mean) ** 2) * w).sum(0) / n)
    t_std = np.maximum(t_std, min_std)
    if shared:
        i_mean, i_std = t_mean, t_std
    else:
        i_mean = inputs.mean(0)
        i_std = np.maximum(inputs.std(0), min_std)
    f = np.float32
    return Standardizer(
        i_mean.astype(f), i_std.astype(f), t_mean.astype(f), t_std.astype(f), shared=shared
    )


class _Block(nn.Module):
    """h + Dropout(ReLU(BN(Linear(h))))."""

    def __init__(self, width: int, dropout: float) -> None:
        super().__init__()
        self.fc = nn.Linear(width, width)
        self.bn = nn.BatchNorm1d(width)
        self.drop = nn.Dropout(dropout)

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        return h + self.drop(torch.relu(self.bn(self.fc(h))))


class PoseRegressor(nn.Module):
    """The MLP with an optional global shortcut, plus its standardisation buffers.

    :meth:`forward` works in standardised space (what training uses);
    :meth:`predict` takes and returns metres.
    """

    def __init__(self, config: RegressorConfig, stats: Standardizer | None = None) -> None:
        super().__init__()
        self.config = config
        J, C, W = config.num_joints, config.channels, int(config.width)
        self.inp = nn.Linear(J * C, W)
        self.blocks = nn.Sequential(*[_Block(W, config.dropout) for _ in range(config.num_blocks)])
        self.out = nn.Linear(W, J * 3)
        if config.zero_init:
            # start from f = 0: the residual variants start at the lifted pose, C-Reg at
            # the mean pose; the first step's gradient reaches the output layer only
            nn.init.zeros_(self.out.weight)
            nn.init.zeros_(self.out.bias)
        self.register_buffer("in_mean", torch.zeros(J, 3))
        self.register_buffer("in_std", torch.ones(J, 3))
        self.register_buffer("out_mean", torch.zeros(J, 3))
        self.register_buffer("out_std", torch.ones(J, 3))
        if stats is not None:
            self.set_stats(stats)

    @property
    def residual(self) -> bool:
        return self.config.residual

    def set_stats(self, stats: Standardizer) -> None:
        """Load standardisation statistics into the buffers."""
        if self.residual and not (
            np.allclose(stats.in_mean, stats.out_mean) and np.allclose(stats.in_std, stats.out_std)
        ):
            raise ConfigError(
                "a residual regressor needs shared input/target statistics "
                "(fit_standardizer(..., shared=True)); see rposelib.pose3d.regressor's docstring"
            )
        for name in ("in_mean", "in_std", "out_mean", "out_std"):
            getattr(self, name).copy_(torch.as_tensor(getattr(stats, name), dtype=torch.float32))

    def stats(self) -> Standardizer:
        """The standardisation statistics held in the buffers."""
        return Standardizer(
            *(
                getattr(self, n).detach().cpu().numpy().copy()
                for n in ("in_mean", "in_std", "out_mean", "out_std")
            ),
            shared=self.residual,
        )

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        """Standardised input (B, J, C) -> standardised pose (B, J, 3).

        For the residual variants the output is ``f(z) + z[..., :3]`` (the shortcut
        drops the confidence column); for C-Reg it is ``f(z)``.
        """
        B = z.shape[0]
        h = self.inp(z.reshape(B, -1))
        h = self.blocks(h)
        y = self.out(h).reshape(B, self.config.num_joints, 3)
        if self.residual:
            y = y + z[..., :3]
        return y

    def standardize(self, lifted: torch.Tensor, conf: torch.Tensor | None = None) -> torch.Tensor:
        """Metres (B, J, 3) [+ conf (B, J)] -> standardised network input (B, J, C)."""
        z = (lifted - self.in_mean) / self.in_std
        if self.config.channels == 4:
            if conf is None:
                raise ShapeError("variant rpose_conf needs the per-joint confidence (B, J)")
            z = torch.cat([z, conf.to(z.dtype)[..., None]], dim=-1)
        return z

    def predict(
        self,
        lifted: np.ndarray | torch.Tensor,
        conf: np.ndarray | torch.Tensor | None = None,
        batch_size: int = 4096,
    ) -> np.ndarray:
        """Refine lifted poses (evaluation mode, no gradient).

        An optimised path (numpy views of the statistics, inference mode, one pass per
        ``batch_size`` poses). The readable version, every layer written out in torch
        (standardise, first linear, the blocks' FC + batch norm + ReLU + skip, last linear,
        shortcut, un-standardise), is ``forward_by_hand`` in notebook 04
        (``notebooks/04_residual_vs_coordinate_regression.ipynb``, "The forward pass by
        hand"); ``tests/test_nb04_regressor_by_hand.py`` checks that both agree.

        The per-call work besides the forward is O(N): the shape checks, one finiteness
        test and the (de)standardisation; a model already in evaluation mode is not
        switched, and N <= ``batch_size`` poses take one pass without copies.

        Args:
            lifted: (N, J, 3) float metres, camera frame (no NaN).
            conf: (N, J) float in [0, 1], needed by ``rpose_conf``.
            batch_size: poses per forward pass.

        Returns:
            (N, J, 3) float32 metres, camera frame.
        """
        if isinstance(lifted, torch.Tensor):
            lifted = lifted.detach().cpu().numpy()
        x = np.asarray(lifted, dtype=np.float32)
        J = self.config.num_joints
        if x.ndim != 3 or x.shape[1:] != (J, 3):
            raise ShapeError(f"lifted has {describe_array(x)}, expected (N, {J}, 3) metres")
        # one sum is finite for finite poses (an overflow to inf falls to the exact test)
        if not math.isfinite(float(x.sum())) and not np.isfinite(x).all():
            raise ShapeError("lifted poses contain NaN/inf; fill missed joints before regressing")
        c = None
        if conf is not None:
            if isinstance(conf, torch.Tensor):
                conf = conf.detach().cpu().numpy()
            c = np.asarray(conf, dtype=np.float32)
            if c.shape != x.shape[:2]:
                raise ShapeError(f"conf has {describe_array(c)}, expected {tuple(x.shape[:2])}")
        if x.shape[0] == 0:
            return np.zeros((0, J, 3), dtype=np.float32)
        was_training = self.training
        if was_training:
            self.eval()
        stats = self._numpy_stats()
        try:
            if torch.is_inference_mode_enabled():
                return self._predict_all(x, c, stats, batch_size)
            with torch.inference_mode():
                return self._predict_all(x, c, stats, batch_size)
        finally:
            if was_training:
                self.train()

    def _predict_all(
        self, x: np.ndarray, c: np.ndarray | None, stats: list[np.ndarray], batch_size: int
    ) -> np.ndarray:
        """:meth:`predict` after its checks, ``batch_size`` poses per pass."""
        if x.shape[0] <= batch_size:
            return self._predict_chunk(x, c, stats)
        return np.concatenate(
            [
                self._predict_chunk(
                    x[s : s + batch_size], None if c is None else c[s : s + batch_size], stats
                )
                for s in range(0, x.shape[0], batch_size)
            ]
        )

    def _numpy_stats(self) -> list[np.ndarray]:
        """numpy views of the four standardisation buffers (cached while they stay put).

        (De)standardising in numpy on views: each elementwise float32 operation rounds
        as torch's does, at a fraction of a tiny tensor op's overhead; the views follow
        in-place updates (:meth:`set_stats`, ``load_state_dict``), and a buffer moved or
        replaced (``.to``, a new tensor) is seen by its data pointer and re-viewed.
        """
        b = self._buffers
        cached = self.__dict__.get("_np_stats")
        if cached is not None:
            tensors, ptrs, arrays = cached
            # the same tensor objects (held here, so ids are not reused) at the same memory
            if all(b[n] is t for n, t in zip(_STAT_BUFFERS, tensors, strict=True)) and ptrs == [
                t.data_ptr() for t in tensors
            ]:
                return arrays
        tensors = [b[n] for n in _STAT_BUFFERS]
        arrays = [t.detach().cpu().numpy() for t in tensors]
        self.__dict__["_np_stats"] = (tensors, [t.data_ptr() for t in tensors], arrays)
        return arrays

    def _predict_chunk(
        self, x: np.ndarray, c: np.ndarray | None, stats: list[np.ndarray]
    ) -> np.ndarray:
        """(B, J, 3) metres [+ (B, J) conf] -> (B, J, 3) float32 metres (inference mode)."""
        in_mean, in_std, out_mean, out_std = stats
        z = (x - in_mean) / in_std
        if self.config.channels == 4:
            if c is None:
                raise ShapeError("variant rpose_conf needs the per-joint confidence (B, J)")
            z = np.concatenate([z, c[..., None]], axis=-1)
        y = self(torch.from_numpy(z)).numpy()
        y *= out_std
        y += out_mean
        return y


_STAT_BUFFERS = ("in_mean", "in_std", "out_mean", "out_std")


def build_regressor(
    variant: str = "rpose",
    width: int = 2048,
    num_blocks: int = 3,
    dropout: float = 0.25,
    stats: Standardizer | None = None,
    seed: int | None = None,
    zero_init: bool = True,
) -> PoseRegressor:
    """A freshly initialised regressor (``seed`` fixes the initial weights)."""
    cfg = RegressorConfig(
        variant=variant, width=width, num_blocks=num_blocks, dropout=dropout, zero_init=zero_init
    )
    if seed is not None:
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            return PoseRegressor(cfg, stats)
    return PoseRegressor(cfg, stats)


def count_parameters(model: nn.Module) -> int:
    """Number of trainable parameters."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad)


def parameter_summary(model: PoseRegressor) -> str:
    """A printed per-layer summary with parameter counts."""
    rows = [("layer", "shape", "params")]
    for name, mod in model.named_modules():
        if isinstance(mod, (nn.Linear, nn.BatchNorm1d)):
            n = sum(p.numel() for p in mod.parameters())
            if isinstance(mod, nn.Linear):
                shape = f"{mod.in_features} -> {mod.out_features}"
            else:
                shape = f"BN({mod.num_features})"
            rows.append((name, shape, f"{n:,}"))
    rows.append(("total", "", f"{count_parameters(model):,}"))
    widths = [max(len(r[i]) for r in rows) for i in range(3)]
    lines = [f"{r[0]:<{widths[0]}}  {r[1]:<{widths[1]}}  {r[2]:>{widths[2]}}" for r in rows]
    head = f"{VARIANT_LABELS[model.config.variant]} ({model.config.variant}), " + (
        "global shortcut x̂ = f(x̄) + x̄" if model.residual else "no shortcut (coordinates)"
    )
    return head + "\n" + "\n".join(lines)


# -- inference speed-ups --------------------------------------------------------------------


class _FusedBlock(nn.Module):
    def __init__(self, fc: nn.Linear) -> None:
        super().__init__()
        self.fc = fc

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        return h + torch.relu(self.fc(h))


def fuse_batchnorm(model: PoseRegressor) -> PoseRegressor:
    """An evaluation-only copy with every BatchNorm folded into its Linear layer.

    ``BN(Wx + b) = γ (Wx + b - μ) / sqrt(σ² + ε) + β`` is again a linear map, so each
    block becomes ``h + ReLU(W' h + b')``; dropout is the identity at inference.
    The outputs equal the evaluation-mode outputs of ``model`` up to float rounding.
    """
    fused = copy.deepcopy(model).eval()
    blocks = []
    for blk in fused.blocks:
        fc, bn = blk.fc, blk.bn
        scale = bn.weight.detach() / torch.sqrt(bn.running_var + bn.eps)
        new = nn.Linear(fc.in_features, fc.out_features)
        with torch.no_grad():
            new.weight.copy_(fc.weight * scale[:, None])
            new.bias.copy_((fc.bias - bn.running_mean) * scale + bn.bias)
        blocks.append(_FusedBlock(new))
    fused.blocks = nn.Sequential(*blocks)
    for p in fused.parameters():
        p.requires_grad_(False)
    return fused


class FastRegressor(nn.Module):
    """Inference-only regressor in metres, with everything foldable folded.

    Built by :func:`fast_regressor` from a trained :class:`PoseRegressor`:

    * BatchNorm folded into its Linear layer (dropout is the identity);
    * the input standardisation folded into the first layer
      (``W (x - μ) / σ + b = (W / σ) x + (b - W μ / σ)``);
    * the output de-standardisation folded into the last layer; with the shared
      statistics of the residual variants the shortcut becomes ``x̂ = x̄ + g(x̄)``
      exactly, in metres;
    * optionally (``int8=True``) the S hidden ``width × width`` layers (99 % of the
      weights and of the work) as int8 with per-output-channel scales and dynamic
      activation quantisation (fbgemm ``quantized::linear_dynamic`` /
      ``linear_relu_dynamic``); the small first and last layers stay float32, so the
      coordinates themselves are never quantised.

    :meth:`forward` takes ``(B, J, C)`` metres (C = 4 with the confidence) and returns
    ``(B, J, 3)`` metres. Use under ``torch.inference_mode()``.
    """

    def __init__(self, model: PoseRegressor, int8: bool = False) -> None:
        super().__init__()
        fused = fuse_batchnorm(model)
        cfg = fused.config
        self.config = cfg
        self.residual = cfg.residual
        self.int8 = bool(int8)
        J, C = cfg.num_joints, cfg.channels
        with torch.no_grad():
            # first layer: fold z = (x - mu) / sigma for the 3 coordinate columns
            w = fused.inp.weight.detach().reshape(-1, J, C).clone()
            b = fused.inp.bias.detach().clone()
            inv = 1.0 / fused.in_std  # (J, 3)
            w3 = w[..., :3] * inv
            b = b - (w3 * fused.in_mean).sum((1, 2))
            w[..., :3] = w3
            self.w_in = nn.Parameter(w.reshape(w.shape[0], J * C).contiguous(), False)
            self.b_in = nn.Parameter(b.contiguous(), False)
            # last layer: y = sigma_o * (W h + b) + mu_o (+ shortcut); with shared stats
            # sigma_o * z + mu_o = x, so the shortcut is the metric input itself
            so = fused.out_std.reshape(-1, 1)
            self.w_out = nn.Parameter((fused.out.weight.detach() * so).contiguous(), False)
            bo = fused.out.bias.detach() * so[:, 0]
            if not self.residual:
                bo = bo + fused.out_mean.reshape(-1)
            self.b_out = nn.Parameter(bo.contiguous(), False)
            self.hidden_w = nn.ParameterList(
                [nn.Parameter(blk.fc.weight.detach().clone(), False) for blk in fused.blocks]
            )
            self.hidden_b = nn.ParameterList(
                [nn.Parameter(blk.fc.bias.detach().clone(), False) for blk in fused.blocks]
            )
        self._packed: list[Any] = []
        if self.int8:
            self._packed = [
                _pack_int8(w, b) for w, b in zip(self.hidden_w, self.hidden_b, strict=True)
            ]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        B, J = x.shape[0], self.config.num_joints
        flat = x.reshape(B, -1)
        h = torch.addmm(self.b_in, flat, self.w_in.t())
        if self.int8:
            lrd = torch.ops.quantized.linear_relu_dynamic
            for p in self._packed:
                h = h + lrd(h, p, True)
        else:
            for w, b in zip(self.hidden_w, self.hidden_b, strict=True):
                h = h + torch.relu_(torch.addmm(b, h, w.t()))
        y = torch.addmm(self.b_out, h, self.w_out.t()).reshape(B, J, 3)
        if self.residual:
            y = y + x[..., :3]
        return y

    @torch.inference_mode()
    def predict(self, lifted: np.ndarray, conf: np.ndarray | None = None) -> np.ndarray:
        """Same contract as :meth:`PoseRegressor.predict`."""
        x = torch.as_tensor(np.asarray(lifted, dtype=np.float32))
        if self.config.channels == 4:
            if conf is None:
                raise ShapeError("variant rpose_conf needs the per-joint confidence (N, J)")
            c = torch.as_tensor(np.asarray(conf, dtype=np.float32))
            x = torch.cat([x, c[..., None]], dim=-1)
        if x.shape[0] == 0:
            return np.zeros((0, self.config.num_joints, 3), np.float32)
        return self(x).numpy().astype(np.float32)


def _pack_int8(weight: torch.Tensor, bias: torch.Tensor) -> Any:
    """Per-output-channel symmetric int8 weights, packed for fbgemm dynamic linear."""
    w = weight.detach().float()
    scale = (w.abs().amax(1) / 127.0).clamp_min(1e-12).double()
    zp = torch.zeros(w.shape[0], dtype=torch.int64)
    qw = torch.quantize_per_channel(w, scale, zp, 0, torch.qint8)
    return torch.ops.quantized.linear_prepack(qw, bias.detach().float())


def fast_regressor(model: PoseRegressor, int8: bool = False) -> FastRegressor:
    """The folded inference model (see :class:`FastRegressor`); quiet about deprecations."""

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return FastRegressor(model, int8=int8).eval()


# -- inputs and checkpoints -----------------------------------------------------------------


def save_regressor(
    path: str | os.PathLike,
    model: PoseRegressor,
    trained_on: dict[str, Any] | None = None,
    extra: dict[str, Any] | None = None,
) -> Path:
    """Write a ``kind="regressor"`` checkpoint (config, weights, standardisation stats)."""

    return save_checkpoint(
        path,
        model.config.variant,
        model.config.to_dict(),
        model.state_dict(),
        stats=model.stats().to_dict(),
        trained_on=trained_on,
        extra=extra,
        kind="regressor",
    )


def load_regressor(
    path: str | os.PathLike, variant: str | None = None, return_checkpoint: bool = False
) -> PoseRegressor | tuple[PoseRegressor, dict[str, Any]]:
    """Read a regressor checkpoint (``torch.load(weights_only=True)``), in eval mode.

    Args:
        path: the ``.pt`` file.
        variant: if given, the required variant.
        return_checkpoint: also return the checkpoint dict (history, provenance).

    Raises:
        CheckpointError: not a regressor checkpoint, wrong variant, inconsistent weights.
    """

    ckpt = load_checkpoint(path, kind="regressor", model=variant)
    cfg_d = dict(ckpt["config"] or {})
    keys = {f.name for f in fields(RegressorConfig)}
    unknown = sorted(str(k) for k in set(cfg_d) - keys)
    if unknown:
        raise CheckpointError(
            f"{path} [config]: unknown regressor option(s) {unknown}; expected some of "
            f"{sorted(keys)}"
        )
    try:
        cfg = RegressorConfig(**cfg_d)
    except ConfigError as exc:
        raise CheckpointError(f"{path} [config]: bad regressor config: {exc}") from None
    if cfg.variant != ckpt["model"]:
        raise CheckpointError(
            f"{path}: config variant {cfg.variant!r} differs from the checkpoint's model "
            f"{ckpt['model']!r}"
        )
    model = PoseRegressor(cfg)
    try:
        model.load_state_dict(dequantize_rows(ckpt["state_dict"], f"{path} [state_dict]"))
    except RuntimeError as exc:
        raise CheckpointError(
            f"{path}: weights do not fit a {cfg.variant} regressor of width {cfg.width}, "
            f"{cfg.num_blocks} blocks: {str(exc).strip().splitlines()[0][:300]}"
        ) from None
    for name in ("in_mean", "in_std", "out_mean", "out_std"):
        buf = getattr(model, name, None)
        if buf is None:
            continue
        ok = bool(torch.isfinite(buf).all()) and (not name.endswith("std") or bool((buf > 0).all()))
        if not ok:
            raise CheckpointError(
                f"{path} [state_dict][{name}]: holds NaN, inf or (for a std) values <= 0; "
                "expected finite standardisation statistics in metres"
            )
    model.eval()
    return (model, ckpt) if return_checkpoint else model


#: Where the shipped compact checkpoints live (``<preset>_<variant>.pt``).
SHIPPED_DIR = DATA_DIR / "regressor"


def load_variants(folder: str | Path, setting: str = "compact") -> tuple[dict, dict]:
    """Every ``<setting>-<variant>.pt`` (or ``<setting>_<variant>.pt``) regressor in ``folder``.

    Returns:
        variant -> model, and variant -> the checkpoint's ``trained_on``.
    """
    models, infos = {}, {}
    for v in VARIANTS:
        p = Path(folder) / f"{setting}-{v}.pt"
        if not p.is_file():
            p = Path(folder) / f"{setting}_{v}.pt"  # shipped naming: data/regressor/itop_rpose.pt
        if p.is_file():
            models[v], ck = load_regressor(p, variant=v, return_checkpoint=True)
            infos[v] = ck.get("trained_on") or {}
    return models, infos
