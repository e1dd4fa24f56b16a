"""PointNet segmentation network for road / not road (thesis 3.4.2, after Qi et al. 2017).

Per-point shared MLPs give local features; a max over all points of the scan gives one global
feature; each point's local feature concatenated with the global one is classified by a second
MLP. The input is (N, C) for one scan (N points on the first axis, so the exported ONNX model's
dynamic axis is the point count), the output (N,) road logits. The T-Nets of the original are
left out: scans arrive in the sensor frame, already aligned.
"""

from __future__ import annotations

from itertools import pairwise

import torch
from torch import nn


class SharedMLP(nn.Sequential):
    """Linear + LayerNorm + ReLU layers applied to every point alike.

    LayerNorm, not PointNet's BatchNorm: a batch here is one scan, whose global feature is the same
    for all its points, so BatchNorm would see zero variance in it while training and blow it up
    at inference.
    """

    def __init__(self, widths: list[int]):
        layers: list[nn.Module] = []
        for c_in, c_out in pairwise(widths):
            layers += [nn.Linear(c_in, c_out), nn.LayerNorm(c_out), nn.ReLU(inplace=True)]
        super().__init__(*layers)


class PointNetSeg(nn.Module):
    def __init__(self, in_channels: int = 5, local_widths: tuple[int, ...] = (64, 64),
                 global_widths: tuple[int, ...] = (128, 256), head_widths: tuple[int, ...] = (128, 64),
                 input_scale: tuple[float, ...] = (0.05, 0.05, 0.5, 1.0, 1.0)):
        super().__init__()
        self.register_buffer("input_scale", torch.tensor(input_scale, dtype=torch.float32))
        self.local = SharedMLP([in_channels, *local_widths])
        self.glob = SharedMLP([local_widths[-1], *global_widths])
        self.head = nn.Sequential(SharedMLP([local_widths[-1] + global_widths[-1], *head_widths]),
                                  nn.Linear(head_widths[-1], 1))

    def forward(self, points: torch.Tensor) -> torch.Tensor:
        local = self.local(points * self.input_scale)
        g = self.glob(local).max(dim=0, keepdim=True).values
        return self.head(torch.cat([local, g.expand(local.shape[0], -1)], dim=1)).squeeze(1)
