"""RPM: the residual pose machine (Martinez-Gonzalez et al., TCSVT 2019), 2 stages, stride 8.

What we followed
----------------
The architecture described in "Efficient convolutional neural networks for
depth-based multi-person pose estimation" (TCSVT 2019) and defined in the
authors' public inference code (idiap/fast_pose_machines: residual feature
extractor and the "rpm cascade" with OpenPose-style stages):

- **Residual module** (``ResBlock``): 3x3 conv + BN + ReLU, 3x3 conv, plus the
  input (through a 1x1 conv when the channel count changes), then BN + ReLU
  (post-activation).
- **Feature extractor** (stride 8, 64 channels): 7x7 conv (1 -> 128) + BN +
  ReLU + 2x2 average pool; Res 128->64; Res 64; 2x2 average pool; Res 64;
  2x2 average pool; 1x1 conv 64 -> 64.
- **Stage 1**, two branches (confidence maps, PAFs): three 3x3 convs + ReLU of
  width 64, a 1x1 conv + ReLU, a 1x1 conv to the outputs.
- **Stages t > 1**: five 7x7 convs + ReLU of width 64, a 1x1 conv + ReLU and a
  1x1 conv to the outputs, per branch; the input is the previous stage's
  heatmaps and PAFs concatenated with the extractor features (OpenPose's
  refinement stages, narrowed to 64 channels). No BatchNorm in the stages.

The authors' released model has 3 stages; the residual-pose paper (IROS 2020,
Table 1) uses 2 stages, which is our default. With J = 15 joints (16 heatmap
channels) and L = 14 limbs (28 PAF channels) this gives 2,805,272 parameters,
1.2% below the paper's 2.84 M.

Where we had to choose
----------------------
- Concatenation order into stage 2 is ``[heatmaps, pafs, features]`` (the
  original puts PAFs first); same parameter count.
- No parameter that a following BatchNorm cancels: the convs of the extractor
  and the shortcut have no bias, and the residual module's second conv has no
  BN of its own (the authors' has one, whose shift the BN after the sum
  removes). Such parameters would get exactly zero gradient; about 1 K fewer.
- Default PyTorch initialisation; linear outputs; channel layout as in
  :mod:`rposelib.pose2d.models`.
- Alignment: the average pools make output cell ``i`` the mean over input
  pixels ``8 i .. 8 i + 7``, exactly the block whose centre ``8 i + 3.5``
  :func:`~rposelib.pose2d.models.heatmap_to_image_coords` returns.
"""

from __future__ import annotations

import torch
from torch import nn

from rposelib.pose2d.base import PoseCNN, StageOutputs, check_positive_int
from rposelib.skeleton import NUM_JOINTS, NUM_LIMBS

__all__ = ["RPM", "ResBlock"]


class ResBlock(nn.Module):
    """3x3 conv + BN + ReLU, 3x3 conv; plus identity (or 1x1 conv) shortcut; then BN + ReLU."""

    def __init__(self, c_in: int, c_out: int) -> None:
        super().__init__()
        self.body = nn.Sequential(
            nn.Conv2d(c_in, c_out, 3, padding=1, bias=False),
            nn.BatchNorm2d(c_out),
            nn.ReLU(inplace=True),
            nn.Conv2d(c_out, c_out, 3, padding=1, bias=False),
        )
        self.shortcut: nn.Module = (
            nn.Identity() if c_in == c_out else nn.Conv2d(c_in, c_out, 1, bias=False)
        )
        self.bn = nn.BatchNorm2d(c_out)
        self.relu = nn.ReLU(inplace=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.relu(self.bn(self.shortcut(x) + self.body(x)))


def _conv_relu(c_in: int, c_out: int, k: int) -> list[nn.Module]:
    return [nn.Conv2d(c_in, c_out, k, padding=k // 2), nn.ReLU(inplace=True)]


def _rpm_branch(c_in: int, width: int, c_out: int, n_convs: int, k: int) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i in range(n_convs):
        layers += _conv_relu(c_in if i == 0 else width, width, k)
    layers += _conv_relu(width, width, 1)
    layers.append(nn.Conv2d(width, c_out, 1))
    return nn.Sequential(*layers)


class RPM(PoseCNN):
    """Residual pose machine: residual extractor + OpenPose-style cascade.

    Args:
        num_joints: J; heatmaps have J + 1 channels (background last).
        num_limbs: L; PAFs have 2 L channels.
        num_stages: stages of the cascade (paper: 2).
        width: channels of the extractor output and of the stages (paper: 64).
        stem_channels: channels of the first 7x7 conv (paper: 128).

    Output stride 8; see :class:`rposelib.pose2d.models.PoseCNN` for the I/O contract.
    """

    arch = "rpm"
    stride = 8
    input_multiple = 8
    CONFIG_KEYS = ("num_stages", "width", "stem_channels")

    def __init__(
        self,
        num_joints: int = NUM_JOINTS,
        num_limbs: int = NUM_LIMBS,
        num_stages: int = 2,
        width: int = 64,
        stem_channels: int = 128,
    ) -> None:
        super().__init__(num_joints, num_limbs)
        check_positive_int("RPM", num_stages=num_stages, width=width, stem_channels=stem_channels)
        num_stages, width, stem_channels = int(num_stages), int(width), int(stem_channels)
        self._config = {"num_stages": num_stages, "width": width, "stem_channels": stem_channels}
        self.num_stages = num_stages
        self.features = nn.Sequential(
            nn.Conv2d(1, stem_channels, 7, padding=3, bias=False),
            nn.BatchNorm2d(stem_channels),
            nn.ReLU(inplace=True),
            nn.AvgPool2d(2),
            ResBlock(stem_channels, width),
            ResBlock(width, width),
            nn.AvgPool2d(2),
            ResBlock(width, width),
            nn.AvgPool2d(2),
            nn.Conv2d(width, width, 1),
        )
        j1, l2 = self.heatmap_channels, self.paf_channels
        self.heatmap_branches = nn.ModuleList()
        self.paf_branches = nn.ModuleList()
        for t in range(num_stages):
            if t == 0:
                c_in, n_convs, k = width, 3, 3
            else:
                c_in, n_convs, k = width + j1 + l2, 5, 7
            self.heatmap_branches.append(_rpm_branch(c_in, width, j1, n_convs, k))
            self.paf_branches.append(_rpm_branch(c_in, width, l2, n_convs, k))

    def forward_padded(self, x: torch.Tensor) -> StageOutputs:
        feats = self.features(x)
        outs: StageOutputs = []
        inp = feats
        for hm_branch, paf_branch in zip(self.heatmap_branches, self.paf_branches, strict=True):
            hm = hm_branch(inp)
            paf = paf_branch(inp)
            outs.append((hm, paf))
            inp = torch.cat([hm, paf, feats], dim=1)
        return outs
