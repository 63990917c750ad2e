"""HG: a 2-stack hourglass (Newell et al., ECCV 2016) with a duplicated PAF head, stride 4.

What we followed
----------------
The stacked hourglass of Newell, Yang and Deng ("Stacked hourglass networks
for human pose estimation", ECCV 2016) in the variant the residual-pose
authors use for depth images (their public inference code, idiap/residual_pose,
and the IROS 2020 paper, Section II-A and Table 1):

- **Bottleneck residual block** (``Bottleneck``): 1x1 conv to ``c_in // 2``
  + BN + ReLU, 3x3 conv + BN + ReLU, 1x1 conv to ``c_out``; shortcut is the
  identity or a 1x1 conv; the sum goes through BN + ReLU (post-activation, as
  in the authors' code; Newell's original block is pre-activation with
  ``c_out // 2`` middle channels).
- **Stem** (stride 4): 7x7 conv stride 2 (1 -> 64) + BN + ReLU, 2x2 max pool,
  blocks 64->64, 64->64, 64->128.
- **Hourglass** of depth 4 with 256 channels: at each of the four resolutions
  three blocks then a 2x2 max pool on the way down, three blocks on the skip
  branch (fed by the same pre-pool features), three blocks at the lowest
  resolution (stride 64), and nearest-neighbour 2x upsampling + addition of
  the skip on the way up.
- **Per stack**: three blocks + 1x1 conv + BN + ReLU ("refinement"); a 1x1
  conv predicting the J + 1 confidence maps and the **duplicated head**, a
  second 1x1 conv predicting the 2 L PAFs (this is the paper's extension of the
  hourglass to bottom-up grouping). Between stacks, the next stack's input is
  ``x + remap(features) + remap(heatmaps) + remap(pafs)`` (three 1x1 convs to
  128 channels), Newell's intermediate-supervision scheme. Every stack is
  supervised.

With J = 15 joints (16 heatmap channels) and L = 14 limbs (28 PAF channels)
this gives 12,850,328 parameters, 0.4% below the paper's 12.9 M.

Where we had to choose
----------------------
- No parameter that a following BatchNorm cancels: convs before a BN have no
  bias, the block's last conv has no BN of its own (the authors' block has a
  BN there, whose shift the BN after the sum removes), shortcut and remapping
  convs have no bias. Such parameters get exactly zero gradient; dropping them
  removes about 64 K parameters and changes no function the block can express
  up to the scale the BN after the sum re-learns.
- The last stack has no remapping convs (the authors' code builds them for
  every stack although the last ones are never used); so every parameter gets a
  gradient. They would add about 38 K parameters.
- The authors resize the frame to 256 px before the network; we run at the
  native resolution instead and pad right/bottom to a multiple of 64 (4 x 2^4)
  so the four poolings are exact (see :mod:`rposelib.pose2d.models`).
- Default PyTorch initialisation; linear outputs; channel layout of
  :mod:`rposelib.pose2d.models`.
- Alignment: the stride-2 7x7 conv and the 2x2 max pool centre output cell
  ``i`` near input pixel ``4 i + 1``, half a pixel from the block centre
  ``4 i + 1.5`` used by :func:`~rposelib.pose2d.models.heatmap_to_image_coords`.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from rposelib.pose2d.base import PoseCNN, StageOutputs, check_positive_int
from rposelib.skeleton import NUM_JOINTS, NUM_LIMBS

__all__ = ["Bottleneck", "Hourglass", "StackedHourglass"]


class Bottleneck(nn.Module):
    """1x1 (c_in/2) + BN + ReLU, 3x3 + BN + ReLU, 1x1 (c_out); plus shortcut; then BN + ReLU."""

    def __init__(self, c_in: int, c_out: int) -> None:
        super().__init__()
        mid = max(c_in // 2, 1)
        self.body = nn.Sequential(
            nn.Conv2d(c_in, mid, 1, bias=False),
            nn.BatchNorm2d(mid),
            nn.ReLU(inplace=True),
            nn.Conv2d(mid, mid, 3, padding=1, bias=False),
            nn.BatchNorm2d(mid),
            nn.ReLU(inplace=True),
            nn.Conv2d(mid, c_out, 1, bias=False),
        )
        self.shortcut: nn.Module = (
            nn.Identity() if c_in == c_out else nn.Conv2d(c_in, c_out, 1, bias=False)
        )
        self.bn = nn.BatchNorm2d(c_out)
        self.relu = nn.ReLU(inplace=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.relu(self.bn(self.shortcut(x) + self.body(x)))


def _blocks(c_in: int, c_out: int, n: int) -> nn.Sequential:
    return nn.Sequential(*[Bottleneck(c_in if i == 0 else c_out, c_out) for i in range(n)])


class Hourglass(nn.Module):
    """One hourglass: ``depth`` poolings down, nearest upsampling + skips up.

    Args:
        c_in: input channels.
        channels: channels inside (and at the output of) the hourglass.
        depth: number of 2x poolings; input H, W must be multiples of 2**depth.
        blocks: bottleneck blocks per position (down, skip, lowest level).
    """

    def __init__(self, c_in: int, channels: int, depth: int = 4, blocks: int = 3) -> None:
        super().__init__()
        self.down = nn.ModuleList(
            [_blocks(c_in if i == 0 else channels, channels, blocks) for i in range(depth)]
        )
        self.skips = nn.ModuleList([_blocks(channels, channels, blocks) for _ in range(depth)])
        self.lowest = _blocks(channels, channels, blocks)
        self.pool = nn.MaxPool2d(2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        skips = []
        for down, skip in zip(self.down, self.skips, strict=True):
            x = down(x)
            skips.append(skip(x))
            x = self.pool(x)
        x = self.lowest(x)
        for s in reversed(skips):
            x = F.interpolate(x, scale_factor=2.0, mode="nearest") + s
        return x


class StackedHourglass(PoseCNN):
    """Stacked hourglass predicting confidence maps and PAFs after every stack.

    Args:
        num_joints: J; heatmaps have J + 1 channels (background last).
        num_limbs: L; PAFs have 2 L channels.
        num_stacks: number of hourglasses, each supervised (paper: 2).
        stem_channels: channels of the 7x7 stem conv (64).
        inter_channels: channels between hourglasses (128).
        hg_channels: channels inside the hourglasses (256).
        depth: poolings per hourglass (4); the input is padded to a multiple of
            ``4 * 2**depth``.
        blocks: bottleneck blocks per hourglass position and in the refinement (3).

    Output stride 4; see :class:`rposelib.pose2d.models.PoseCNN` for the I/O contract.
    """

    arch = "hg"
    stride = 4
    input_multiple = 64
    CONFIG_KEYS = (
        "num_stacks",
        "stem_channels",
        "inter_channels",
        "hg_channels",
        "depth",
        "blocks",
    )

    def __init__(
        self,
        num_joints: int = NUM_JOINTS,
        num_limbs: int = NUM_LIMBS,
        num_stacks: int = 2,
        stem_channels: int = 64,
        inter_channels: int = 128,
        hg_channels: int = 256,
        depth: int = 4,
        blocks: int = 3,
    ) -> None:
        super().__init__(num_joints, num_limbs)
        check_positive_int(
            "StackedHourglass",
            num_stacks=num_stacks,
            stem_channels=stem_channels,
            inter_channels=inter_channels,
            hg_channels=hg_channels,
            depth=depth,
            blocks=blocks,
        )
        num_stacks, stem, inter = int(num_stacks), int(stem_channels), int(inter_channels)
        hg_c, depth, blocks = int(hg_channels), int(depth), int(blocks)
        self._config = {
            "num_stacks": num_stacks,
            "stem_channels": stem,
            "inter_channels": inter,
            "hg_channels": hg_c,
            "depth": depth,
            "blocks": blocks,
        }
        self.num_stages = num_stacks
        self.input_multiple = 4 * 2**depth
        self.stem = nn.Sequential(
            nn.Conv2d(1, stem, 7, stride=2, padding=3, bias=False),
            nn.BatchNorm2d(stem),
            nn.ReLU(inplace=True),
            nn.MaxPool2d(2),
            Bottleneck(stem, stem),
            Bottleneck(stem, stem),
            Bottleneck(stem, inter),
        )
        j1, l2 = self.heatmap_channels, self.paf_channels
        self.hourglasses = nn.ModuleList(
            [Hourglass(inter, hg_c, depth, blocks) for _ in range(num_stacks)]
        )
        self.refine = nn.ModuleList(
            [
                nn.Sequential(
                    _blocks(hg_c, hg_c, blocks),
                    nn.Conv2d(hg_c, hg_c, 1, bias=False),
                    nn.BatchNorm2d(hg_c),
                    nn.ReLU(inplace=True),
                )
                for _ in range(num_stacks)
            ]
        )
        self.heatmap_heads = nn.ModuleList([nn.Conv2d(hg_c, j1, 1) for _ in range(num_stacks)])
        self.paf_heads = nn.ModuleList([nn.Conv2d(hg_c, l2, 1) for _ in range(num_stacks)])
        n_remap = num_stacks - 1
        self.remap_features = nn.ModuleList(
            [nn.Conv2d(hg_c, inter, 1, bias=False) for _ in range(n_remap)]
        )
        self.remap_heatmaps = nn.ModuleList(
            [nn.Conv2d(j1, inter, 1, bias=False) for _ in range(n_remap)]
        )
        self.remap_pafs = nn.ModuleList(
            [nn.Conv2d(l2, inter, 1, bias=False) for _ in range(n_remap)]
        )

    def forward_padded(self, x: torch.Tensor) -> StageOutputs:
        x = self.stem(x)
        outs: StageOutputs = []
        for t in range(self.num_stages):
            y = self.refine[t](self.hourglasses[t](x))
            hm = self.heatmap_heads[t](y)
            paf = self.paf_heads[t](y)
            outs.append((hm, paf))
            if t < self.num_stages - 1:
                x = (
                    x
                    + self.remap_features[t](y)
                    + self.remap_heatmaps[t](hm)
                    + self.remap_pafs[t](paf)
                )
        return outs
