"""Submanifold sparse-convolution U-Net for road / not road on voxelised scans (thesis 3.4.2, SparseConvNet [38]).

Points are voxelised (``voxelize``: mean of each voxel's point inputs); a U-Net of spconv
submanifold blocks (``SubMBlock``), strided sparse downsampling (``Down``) and inverse
convolutions (``Up``, sharing the down layer's indices) labels every occupied voxel, and each
point takes its voxel's logit. Runs on CPU (float32) and GPU.

Not exportable to ONNX: spconv's convolutions are Python ``autograd.Function``s calling its
cumm C++/CUDA kernels, not registered torch ops, so the TorchScript tracer behind
``torch.onnx.export(..., dynamo=False)`` cannot record them (spconv 2.3.8 fails in the first
SubMConv3d, ``RuntimeError: unordered_map::at`` in ``spconv/pytorch/conv.py:_conv_forward``), and
ONNX has no sparse-convolution operator to map them to. The car runtime therefore runs the SVM or
PointNet ONNX models (``src.runtime.maplite.perception.road_segmenter``); this network is evaluated in torch.
"""

from __future__ import annotations

import spconv.pytorch as spconv
import spconv.pytorch.ops as spconv_ops
import torch
from torch import nn

if not torch.cuda.is_available():
    # spconv 2.3's backward asks torch.cuda.current_stream() even for CPU tensors, which fails
    # on CPU-only builds; a null stream is what its CPU kernels ignore anyway.
    spconv_ops.get_current_stream = lambda: 0


def voxelize(xyz: torch.Tensor, inputs: torch.Tensor, voxel_size: float, extent: tuple[float, float, float]):
    """Mean inputs per occupied voxel within +-extent (x, y, z) metres.

    Returns (voxel features (M, C), coords (M, 4) int32 [batch 0, z, y, x], spatial shape [z, y, x],
    point -> voxel index (N,), -1 for points outside the grid).
    """
    ext = torch.tensor(extent, dtype=xyz.dtype, device=xyz.device)
    grid = ((xyz + ext) / voxel_size).floor().long()
    shape = (2 * ext / voxel_size).ceil().long()
    inside = ((grid >= 0) & (grid < shape)).all(dim=1)
    key = (grid[:, 2] * shape[1] + grid[:, 1]) * shape[0] + grid[:, 0]
    uniq, inverse = torch.unique(key[inside], return_inverse=True)
    m = len(uniq)
    feats = torch.zeros(m, inputs.shape[1], dtype=inputs.dtype, device=inputs.device)
    feats.index_add_(0, inverse, inputs[inside])
    count = torch.zeros(m, dtype=inputs.dtype, device=inputs.device).index_add_(0, inverse, torch.ones_like(inverse, dtype=inputs.dtype))
    feats = feats / count[:, None]
    x = uniq % shape[0]
    y = (uniq // shape[0]) % shape[1]
    z = uniq // (shape[0] * shape[1])
    coords = torch.stack([torch.zeros_like(z), z, y, x], dim=1).int()
    point_voxel = torch.full((len(xyz),), -1, dtype=torch.long, device=xyz.device)
    point_voxel[inside] = inverse
    return feats, coords, [int(shape[2]), int(shape[1]), int(shape[0])], point_voxel


class SubMBlock(spconv.SparseSequential):
    """Two submanifold 3x3x3 convolutions with BatchNorm and ReLU (keep the active sites)."""

    def __init__(self, c_in: int, c_out: int, key: str):
        super().__init__(
            spconv.SubMConv3d(c_in, c_out, 3, padding=1, bias=False, indice_key=key), nn.BatchNorm1d(c_out), nn.ReLU(),
            spconv.SubMConv3d(c_out, c_out, 3, padding=1, bias=False, indice_key=key), nn.BatchNorm1d(c_out), nn.ReLU(),
        )


class Down(spconv.SparseSequential):
    def __init__(self, c_in: int, c_out: int, key: str):
        super().__init__(spconv.SparseConv3d(c_in, c_out, 2, stride=2, bias=False, indice_key=key),
                         nn.BatchNorm1d(c_out), nn.ReLU())


class Up(spconv.SparseSequential):
    def __init__(self, c_in: int, c_out: int, key: str):
        super().__init__(spconv.SparseInverseConv3d(c_in, c_out, 2, bias=False, indice_key=key),
                         nn.BatchNorm1d(c_out), nn.ReLU())


class SparseConvUNet(nn.Module):
    """U-Net over sparse voxels: ``forward(xyz (N, 3), inputs (N, C)) -> (N,)`` road logits per point."""

    def __init__(self, in_channels: int = 4, widths: tuple[int, ...] = (16, 32, 64), voxel_size: float = 0.3,
                 extent: tuple[float, float, float] = (76.8, 76.8, 4.8),
                 input_scale: tuple[float, ...] = (0.5, 1.0, 0.2, 1.0)):
        super().__init__()
        self.voxel_size, self.extent = voxel_size, tuple(extent)
        self.register_buffer("input_scale", torch.tensor(input_scale, dtype=torch.float32))
        self.stem = SubMBlock(in_channels, widths[0], "subm0")
        self.encoders = nn.ModuleList()
        self.downs = nn.ModuleList()
        self.ups = nn.ModuleList()
        self.decoders = nn.ModuleList()
        for level in range(1, len(widths)):
            self.downs.append(Down(widths[level - 1], widths[level], f"down{level}"))
            self.encoders.append(SubMBlock(widths[level], widths[level], f"subm{level}"))
        for level in range(len(widths) - 1, 0, -1):
            self.ups.append(Up(widths[level], widths[level - 1], f"down{level}"))
            self.decoders.append(SubMBlock(2 * widths[level - 1], widths[level - 1], f"subm{level - 1}"))
        self.head = nn.Linear(widths[0], 1)

    def forward(self, xyz: torch.Tensor, inputs: torch.Tensor) -> torch.Tensor:
        feats, coords, shape, point_voxel = voxelize(xyz, inputs * self.input_scale, self.voxel_size, self.extent)
        x = self.stem(spconv.SparseConvTensor(feats, coords, shape, 1))
        skips = [x]
        for down, enc in zip(self.downs, self.encoders):
            x = enc(down(x))
            skips.append(x)
        skips.pop()
        for up, dec in zip(self.ups, self.decoders):
            x = up(x)
            skip = skips.pop()
            x = dec(x.replace_feature(torch.cat([x.features, skip.features], dim=1)))
        voxel_logits = self.head(x.features).squeeze(1)
        out = torch.full((len(xyz),), -10.0, dtype=voxel_logits.dtype, device=voxel_logits.device)
        inside = point_voxel >= 0
        out[inside] = voxel_logits[point_voxel[inside]]
        return out
