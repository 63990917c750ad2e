"""MPM: the MobileNet pose machine (Martinez-Gonzalez et al., TCSVT 2019), 4 stages, stride 8.

What we followed
----------------
The architecture is the one the authors describe in "Efficient convolutional
neural networks for depth-based multi-person pose estimation" (TCSVT 2019) and
define in their public inference code (idiap/fast_pose_machines, MobileNet
feature extractor in its "flat" variant and the "mobilenet cascade"):

- **Depthwise-separable block** (``DSConv``): 3x3 depthwise conv + BN + ReLU,
  then 1x1 pointwise conv + BN + ReLU, convolutions without bias.
- **Residual depthwise block** (``ResDSConv``): a ``DSConv`` whose output is
  added to its input, followed by BN + ReLU (post-activation).
- **Feature extractor** (stride 8, 64 channels): 7x7 conv stride 2 (1 -> 32,
  no bias) + BN + ReLU; DS 32->64; Res-DS 64; DS 64->64 stride 2; Res-DS 64;
  DS 64; Res-DS 64; DS 64->64 stride 2; DS 64.
- **Cascade** of 4 stages, each with two branches (confidence maps and PAFs) of
  five DS blocks of width 64, a 1x1 conv + ReLU and a 1x1 conv to the output
  channels. Stage ``t > 1`` sees the concatenation of the previous stage's
  heatmaps and PAFs with the extractor features (OpenPose's cascade).

With J = 15 joints (16 heatmap channels) and L = 14 limbs (28 PAF channels)
this gives 300,680 parameters, 1.4% below the 304.9 K of the paper's Table 1
(the paper's count was presumably for its own channel layout).

Where we had to choose
----------------------
- Concatenation order into stage ``t > 1`` is ``[heatmaps, pafs, features]``
  (the original puts PAFs first); it does not change the parameter count.
- Weights use PyTorch's default initialisation (the paper does not give one).
- The outputs are linear; the channel layout (background last, PAF (x, y)
  pairs per limb) is the library's contract in :mod:`rposelib.pose2d.models`.
- Receptive-field alignment: the strided 7x7/3x3 convs with "same" padding
  centre output cell ``i`` on input pixel ``8 i``, 3.5 px from the block
  centre ``8 i + 3.5`` that :func:`~rposelib.pose2d.models.heatmap_to_image_coords`
  uses; the network learns the half-block shift from the targets.
"""

from __future__ import annotations

import torch
from torch import nn

from rposelib.pose2d.base import PoseCNN, StageOutputs, check_positive_int
from rposelib.skeleton import NUM_JOINTS, NUM_LIMBS

__all__ = ["MPM", "DSConv", "ResDSConv"]


class DSConv(nn.Sequential):
    """Depthwise-separable conv: dw 3x3 (stride s) + BN + ReLU, pw 1x1 + BN + ReLU."""

    def __init__(self, c_in: int, c_out: int, stride: int = 1) -> None:
        super().__init__(
            nn.Conv2d(c_in, c_in, 3, stride=stride, padding=1, groups=c_in, bias=False),
            nn.BatchNorm2d(c_in),
            nn.ReLU(inplace=True),
            nn.Conv2d(c_in, c_out, 1, bias=False),
            nn.BatchNorm2d(c_out),
            nn.ReLU(inplace=True),
        )


class ResDSConv(nn.Module):
    """Residual depthwise-separable block (same channels, stride 1): BN(x + DS(x)), ReLU."""

    def __init__(self, channels: int) -> None:
        super().__init__()
        self.body = DSConv(channels, channels)
        self.bn = nn.BatchNorm2d(channels)
        self.relu = nn.ReLU(inplace=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.relu(self.bn(x + self.body(x)))


def _mpm_branch(c_in: int, width: int, c_out: int, depth: int) -> nn.Sequential:
    layers: list[nn.Module] = [DSConv(c_in if i == 0 else width, width) for i in range(depth)]
    layers += [nn.Conv2d(width, width, 1), nn.ReLU(inplace=True), nn.Conv2d(width, c_out, 1)]
    return nn.Sequential(*layers)


class MPM(PoseCNN):
    """MobileNet pose machine: MobileNet-style extractor + cascade of depthwise-separable stages.

    Args:
        num_joints: J; heatmaps have J + 1 channels (background last).
        num_limbs: L; PAFs have 2 L channels.
        num_stages: number of cascade stages (paper: 4).
        width: channels of the extractor output and of every stage (paper: 64).
        stem_channels: channels of the first 7x7 conv (paper: 32).
        stage_depth: depthwise-separable blocks per stage branch (paper: 5).

    Output stride 8; see :class:`rposelib.pose2d.models.PoseCNN` for the I/O contract.
    """

    arch = "mpm"
    stride = 8
    input_multiple = 8
    CONFIG_KEYS = ("num_stages", "width", "stem_channels", "stage_depth")

    def __init__(
        self,
        num_joints: int = NUM_JOINTS,
        num_limbs: int = NUM_LIMBS,
        num_stages: int = 4,
        width: int = 64,
        stem_channels: int = 32,
        stage_depth: int = 5,
    ) -> None:
        super().__init__(num_joints, num_limbs)
        check_positive_int(
            "MPM",
            num_stages=num_stages,
            width=width,
            stem_channels=stem_channels,
            stage_depth=stage_depth,
        )
        num_stages, width = int(num_stages), int(width)
        stem_channels, stage_depth = int(stem_channels), int(stage_depth)
        self._config = {
            "num_stages": num_stages,
            "width": width,
            "stem_channels": stem_channels,
            "stage_depth": stage_depth,
        }
        self.num_stages = num_stages
        self.features = nn.Sequential(
            nn.Conv2d(1, stem_channels, 7, stride=2, padding=3, bias=False),
            nn.BatchNorm2d(stem_channels),
            nn.ReLU(inplace=True),
            DSConv(stem_channels, width),
            ResDSConv(width),
            DSConv(width, width, stride=2),
            ResDSConv(width),
            DSConv(width, width),
            ResDSConv(width),
            DSConv(width, width, stride=2),
            DSConv(width, width),
        )
        j1, l2 = self.heatmap_channels, self.paf_channels
        self.heatmap_branches = nn.ModuleList()
        self.paf_branches = nn.ModuleList()
        for t in range(num_stages):
            c_in = width if t == 0 else width + j1 + l2
            self.heatmap_branches.append(_mpm_branch(c_in, width, j1, stage_depth))
            self.paf_branches.append(_mpm_branch(c_in, width, l2, stage_depth))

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
